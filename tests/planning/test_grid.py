"""Obstacle rasterisation: windowed discs and polygons equal a whole-tile rasterisation, and the
grown margin equals a Euclidean distance transform of it (scipy's, as the oracle)."""

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.grid import ObstacleGrid


def _whole_tile(width, height, discs, polygons):
    """Pixel centres tested against every shape over the whole tile (no windows)."""
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    out = np.zeros((height, width), bool)
    for x, y, r in discs:
        out |= (xs - x) ** 2 + (ys - y) ** 2 <= r * r
    for poly in polygons:
        inside = np.zeros_like(out)
        for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1]):
            if y0 != y1:
                crosses = (ys >= min(y0, y1)) & (ys < max(y0, y1))
                inside ^= crosses & (xs < x0 + (ys - y0) * (x1 - x0) / (y1 - y0))
        out |= inside
    return out


@pytest.mark.parametrize('seed', range(5))
def test_windowed_rasterisation_equals_whole_tile(seed):
    rng = np.random.default_rng(seed)
    width, height = 97, 83
    discs = [(float(rng.uniform(-20, 117)), float(rng.uniform(-20, 103)),
              float(rng.uniform(0, 25))) for _ in range(6)]
    discs.append((10.5, 10.5, 0.0))  # radius 0 on a pixel centre: just that pixel
    polygons = [[(float(x), float(y)) for x, y in rng.uniform(-15, 110, (int(k), 2))]
                for k in rng.integers(3, 7, 4)]
    grid = ObstacleGrid.from_obstacles(width, height, 1.0, discs=discs, polygons=polygons)
    expected = _whole_tile(width, height, discs, polygons)
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(grid.occupied, expected)


def _pooled(pixels, cell_px, shape):
    """Cells holding any True pixel centre (the module's pooling rule, pixel by pixel)."""
    cells = np.zeros(shape, bool)
    rows = np.floor((np.arange(pixels.shape[0]) + 0.5) / cell_px).astype(int)
    cols = np.floor((np.arange(pixels.shape[1]) + 0.5) / cell_px).astype(int)
    rr, cc = np.nonzero(pixels)
    cells[rows[rr], cols[cc]] = True
    return cells


@pytest.mark.parametrize('seed', range(40))
def test_margin_equals_distance_transform(seed):
    rng = np.random.default_rng(100 + seed)
    width, height = int(rng.integers(5, 130)), int(rng.integers(5, 130))
    cell_px = float(rng.choice([1.0, 2.0, 3.3, 5.0, 7.5]))
    metres_per_px = (1.0, 1.0) if seed % 4 == 0 else \
        (float(rng.uniform(0.3, 2.0)), float(rng.uniform(0.3, 2.0)))
    margin = float(rng.choice([1.0, 2.0, rng.uniform(0.1, 40.0)]))
    discs = [(float(rng.uniform(-10, width + 10)), float(rng.uniform(-10, height + 10)),
              float(rng.uniform(0, 8)))]
    polygons = [[(float(x), float(y)) for x, y in rng.uniform(-15, 140, (int(k), 2))]
                for k in rng.integers(3, 8, 2)]
    grid = ObstacleGrid.from_obstacles(width, height, cell_px, discs=discs, polygons=polygons,
                                       margin_m=margin, metres_per_px=metres_per_px)
    pixels = _whole_tile(width, height, discs, polygons)
    if pixels.any():
        mx, my = metres_per_px
        pixels = distance_transform_edt(~pixels, sampling=(my, mx)) <= margin
    np.testing.assert_array_equal(grid.occupied, _pooled(pixels, cell_px, grid.occupied.shape))


def test_margin_on_exact_pixel_distances():
    """A margin of exactly k pixels reaches the pixels k away and not one further."""
    grid = ObstacleGrid.from_obstacles(21, 21, 1.0, discs=[(10.5, 10.5, 0.0)], margin_m=3.0)
    rows, cols = np.nonzero(grid.occupied)
    d2 = (rows - 10) ** 2 + (cols - 10) ** 2
    assert d2.max() == 9 and grid.occupied[10, 13] and grid.occupied[10, 7]
    assert not grid.occupied[12, 13]   # sqrt(13) > 3
    assert grid.occupied.sum() == sum(1 for r in range(-3, 4) for c in range(-3, 4)
                                      if r * r + c * c <= 9)


@pytest.mark.parametrize('cell_px', [5.0, 3.3])
def test_a_grid_reaching_points_off_the_tile_keeps_the_tile_in_place(cell_px):
    tile = ObstacleGrid.from_obstacles(101, 77, cell_px, discs=[(30.0, 40.0, 9.0)],
                                       polygons=[[(90, 0), (101, 0), (101, 77)]])
    assert tile.reaching([(50.0, 50.0)]) == (tile, (0.0, 0.0))
    wide, (dx, dy) = tile.reaching([(-40.0, 30.0), (130.0, 90.0)], pad_cells=2)
    assert dx > 40.0 and dy == 0.0
    for x, y in ((-40.0, 30.0), (130.0, 90.0)):
        assert wide.is_free(x + dx, y + dy)
    left, top = round(dx / cell_px), round(dy / cell_px)
    np.testing.assert_array_equal(
        wide.occupied[top:top + tile.n_rows, left:left + tile.n_cols], tile.occupied)
    assert wide.occupied.sum() == tile.occupied.sum(), 'the ground around the tile is free'
    for x, y in ((30.0, 40.0), (100.0, 70.0), (0.5, 0.5)):   # the same cell either way
        assert wide.is_free(x + dx, y + dy) == tile.is_free(x, y)
    assert wide.step_lengths() == tile.step_lengths()


def test_a_grid_too_large_to_reach_a_point_is_outside_map():
    tile = ObstacleGrid.from_obstacles(100, 100, 5.0)
    with pytest.raises(PlanningError) as caught:
        tile.reaching([(5000.0, 5000.0)], max_cells=10_000)
    assert caught.value.code == PlanningCode.OUTSIDE_MAP and '10000' in caught.value.message
