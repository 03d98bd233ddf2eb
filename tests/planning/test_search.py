"""A* and Dijkstra against scipy's csgraph Dijkstra; shortened paths against a segment check."""

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from vlpa_planning import astar
from vlpa_planning.astar import GridSearch
from vlpa_planning.grid import ObstacleGrid


def _reference_costs(occ, steps, source):
    """Independent all-cell Dijkstra with the same move rules (no corner cutting)."""
    sx, sy, sd = steps
    rows, cols = occ.shape
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if occ[r, c]:
                continue
            for dr, dc, cost in ((0, 1, sx), (1, 0, sy), (1, 1, sd), (1, -1, sd)):
                nr, nc = r + dr, c + dc
                if not (0 <= nr < rows and 0 <= nc < cols) or occ[nr, nc]:
                    continue
                if dr and dc and (occ[r, nc] or occ[nr, c]):
                    continue
                src.append(r * cols + c)
                dst.append(nr * cols + nc)
                w.append(cost)
    graph = coo_matrix((w, (src, dst)), shape=(occ.size, occ.size)).tocsr()
    return dijkstra(graph, directed=False, indices=source)


def _segment_hits_cell(p, q, r, c):
    """Liang-Barsky: does segment p-q (cell units) meet the closed square [c,c+1]x[r,r+1]?"""
    t0, t1 = 0.0, 1.0
    d = (q[0] - p[0], q[1] - p[1])
    for lo, hi, start, delta in ((c, c + 1, p[0], d[0]), (r, r + 1, p[1], d[1])):
        if abs(delta) < 1e-15:
            if start < lo - 1e-12 or start > hi + 1e-12:
                return False
            continue
        a, b = (lo - start) / delta, (hi - start) / delta
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1 + 1e-12:
            return False
    return True


def assert_collision_free(grid, points):
    cell = grid.cell_px
    for p, q in zip(points, points[1:]):
        pc, qc = (p[0] / cell, p[1] / cell), (q[0] / cell, q[1] / cell)
        r0, r1 = int(math.floor(min(pc[1], qc[1]))) - 1, int(math.floor(max(pc[1], qc[1]))) + 1
        c0, c1 = int(math.floor(min(pc[0], qc[0]))) - 1, int(math.floor(max(pc[0], qc[0]))) + 1
        for r in range(max(r0, 0), min(r1, grid.n_rows - 1) + 1):
            for c in range(max(c0, 0), min(c1, grid.n_cols - 1) + 1):
                if grid.occupied[r, c]:
                    assert not _segment_hits_cell(pc, qc, r, c), (p, q, r, c)


def _random_grid(seed, shape=(40, 50), density=0.3, mpp=(1.0, 1.0)):
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < density
    return ObstacleGrid(occ, 2.0, shape[1] * 2, shape[0] * 2, mpp), rng


@pytest.mark.parametrize('seed', range(6))
def test_astar_and_dijkstra_costs_match_reference(seed):
    grid, rng = _random_grid(seed, mpp=(1.0, 1.0) if seed % 2 else (1.5, 1.47))
    search = GridSearch(grid)
    free = np.argwhere(~grid.occupied)
    src = free[rng.integers(len(free))]
    index = src[0] * grid.n_cols + src[1]
    ref_units = _reference_costs(grid.occupied, search.step_units, index)
    ref_float = _reference_costs(grid.occupied, grid.step_lengths(), index)
    e = search.rounding_error()
    assert 0 <= e <= 0.5 / astar.STEP_UNITS
    goals = free[rng.choice(len(free), 25, replace=False)]
    sp = grid.cell_centre(*src)
    reached = 0
    for g in goals:
        gp = grid.cell_centre(*g)
        k = g[0] * grid.n_cols + g[1]
        units = search.grid_cost_units(sp, gp)
        if math.isinf(ref_units[k]):
            assert units == -1 and search.grid_cost(sp, gp) == math.inf
            continue
        reached += 1
        # A* on integer costs is optimal: exactly scipy's Dijkstra on the same integer steps.
        assert units == ref_units[k]
        # Measured in ground units, its path is no shorter than the float optimum and longer
        # by at most the rounding bound.
        length = search.grid_cost(sp, gp)
        assert ref_float[k] - 1e-9 <= length <= ref_float[k] * (1 + e) / (1 - e) + 1e-9
    assert reached > 5
    # The multi-target Dijkstra reaches the same set, and never reports less than straight.
    dists = search.distances_from(sp, [grid.cell_centre(*g) for g in goals], smooth=False)
    for g, d in zip(goals, dists):
        expected = ref_float[g[0] * grid.n_cols + g[1]]
        assert math.isfinite(d) == math.isfinite(expected)
        if math.isfinite(d):
            assert d <= expected * (1 + e) / (1 - e) + 1e-9
            assert d >= grid.ground_distance(sp, grid.cell_centre(*g)) - 1e-9


def test_integer_steps_keep_the_heuristic_consistent():
    for steps in ((1.0, 1.0, math.sqrt(2)), (1.5, 1.47, math.hypot(1.5, 1.47)),
                  (3.0, 0.001, math.hypot(3.0, 0.001))):
        ix, iy, idiag = astar.integer_steps(steps)
        assert min(ix, iy) == astar.STEP_UNITS
        assert max(ix, iy) <= idiag <= ix + iy


@pytest.mark.parametrize('seed', range(6))
def test_paths_are_collision_free_and_shortening_helps(seed):
    grid, rng = _random_grid(100 + seed, density=0.25)
    search = GridSearch(grid)
    free = np.argwhere(~grid.occupied)
    found = 0
    for _ in range(30):
        a, b = free[rng.choice(len(free), 2, replace=False)]
        # random points inside the free cells, not only centres
        pa = ((a[1] + rng.random()) * grid.cell_px, (a[0] + rng.random()) * grid.cell_px)
        pb = ((b[1] + rng.random()) * grid.cell_px, (b[0] + rng.random()) * grid.cell_px)
        raw = search.astar(pa, pb, smooth=False)
        short = search.astar(pa, pb, smooth=True)
        assert (raw is None) == (short is None)
        if raw is None:
            continue
        found += 1
        assert raw.points[0] == pa and raw.points[-1] == pb
        assert short.points[0] == pa and short.points[-1] == pb
        assert_collision_free(grid, raw.points)
        assert_collision_free(grid, short.points)
        assert short.length <= raw.length + 1e-9
        # one length either way, no longer than the raw path shortened from its start alone
        assert search.astar(pb, pa).length == pytest.approx(short.length, rel=1e-12)
        assert search.astar(pb, pa, smooth=False).length == pytest.approx(raw.length, rel=1e-12)
        assert short.length <= search.path_length(search.shorten(list(raw.points))) + 1e-9
    assert found > 5


def test_line_clear_blocks_corner_touch():
    occ = np.zeros((3, 3), bool)
    occ[0, 1] = occ[1, 0] = True
    grid = ObstacleGrid(occ, 1.0, 3, 3)
    search = GridSearch(grid)
    # The diagonal from cell (0,0) to (1,1) only touches the occupied cells at a corner.
    assert not search.line_clear((0.5, 0.5), (1.5, 1.5))
    assert search.astar((0.5, 0.5), (1.5, 1.5)) is None
    assert search.line_clear((1.5, 1.5), (2.5, 2.5))


def test_unreachable_is_inf():
    occ = np.zeros((5, 5), bool)
    occ[:, 2] = True
    grid = ObstacleGrid(occ, 1.0, 5, 5)
    search = GridSearch(grid)
    assert search.grid_cost((0.5, 0.5), (4.5, 4.5)) == math.inf
    assert np.isinf(search.distances_from((0.5, 0.5), [(4.5, 0.5), (1.5, 4.5)])[0])


@pytest.mark.parametrize('seed', range(3))
def test_pairwise_astar_and_dijkstra_matrix_rows_agree(seed, monkeypatch):
    grid, rng = _random_grid(200 + seed, density=0.2)
    free = np.argwhere(~grid.occupied)
    pts = [grid.cell_centre(*c) for c in free[rng.choice(len(free), 12, replace=False)]]
    rows = {}
    for limit in (0, 1000):  # always one Dijkstra / always one A* per blocked target
        monkeypatch.setattr(astar, 'PAIRWISE_MAX_BLOCKED', limit)
        rows[limit] = GridSearch(grid).distances_from(pts[0], pts[1:], smooth=False)
    assert np.isinf(rows[0]).tolist() == np.isinf(rows[1000]).tolist()
    finite = np.isfinite(rows[0])
    assert finite.sum() > 5
    np.testing.assert_allclose(rows[0][finite], rows[1000][finite], rtol=1e-12)
