"""Fly-around orbits that touch obstacles: exact circle-vs-cell test against dense sampling."""

import math

import numpy as np
import pytest

from vlpa_planning import planner
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.grid import ObstacleGrid

MPP = (1.5, 1.47)


def _sampled_gap(grid, x, y, radius, n=20000):
    """Smallest pixel distance from dense samples of the orbit to any occupied closed cell."""
    angles = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    mx, my = grid.metres_per_px
    sx = x + radius / mx * np.cos(angles)
    sy = y + radius / my * np.sin(angles)
    rr, cc = np.nonzero(grid.occupied)
    cp = grid.cell_px
    dx = np.maximum(0.0, np.maximum(cc[:, None] * cp - sx, sx - (cc[:, None] + 1) * cp))
    dy = np.maximum(0.0, np.maximum(rr[:, None] * cp - sy, sy - (rr[:, None] + 1) * cp))
    return float(np.hypot(dx, dy).min())


def test_orbit_near_a_lake_conflicts_and_clear_or_enclosing_orbits_do_not():
    grid = ObstacleGrid.from_obstacles(512, 512, 5.0, discs=[(250, 250, 40)], margin_m=5.0,
                                       metres_per_px=MPP)
    beside = (250.0, 340.0)          # 50 px below the lake's edge, about 73 m (+5 m margin)
    centre_free = (400.0, 400.0)
    assert not grid.circle_touches_obstacle(*beside, 60.0)
    assert grid.circle_touches_obstacle(*beside, 80.0)
    # An orbit that encloses the whole lake does not cross it.
    assert not grid.circle_touches_obstacle(*beside, 250.0)
    assert not grid.circle_touches_obstacle(*centre_free, 80.0)


@pytest.mark.parametrize('seed', range(6))
def test_exact_orbit_check_agrees_with_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((30, 40)) < 0.04
    grid = ObstacleGrid(occ, 5.0, 200, 150, MPP)
    decided = 0
    for _ in range(40):
        x, y = rng.random(2) * (200, 150)
        radius = float(rng.uniform(2.0, 60.0))
        gap = _sampled_gap(grid, x, y, radius)
        hit = grid.circle_touches_obstacle(x, y, radius)
        if gap == 0.0:
            assert hit, (x, y, radius)
            decided += 1
        elif gap > 0.05:
            assert not hit, (x, y, radius, gap)
            decided += 1
    assert decided >= 30


def test_bad_orbit_radius_is_rejected():
    grid = ObstacleGrid(np.zeros((4, 4), bool), 5.0, 20, 20)
    for radius in (0.0, -3.0, math.nan):
        with pytest.raises(PlanningError) as err:
            planner.fit_orbits(grid, [(5.0, 5.0)], radius, 1.0)
        assert err.value.code == PlanningCode.INVALID_INPUT


def test_an_orbit_crossing_a_lake_is_fitted_smaller_and_clear_or_flown_over():
    grid = ObstacleGrid.from_obstacles(512, 512, 5.0, discs=[(250, 250, 40)], margin_m=5.0,
                                       metres_per_px=MPP)
    beside = (250.0, 340.0)      # about 73 m below the lake's edge, its margin 5 m more
    close = (250.0, 297.0)       # about 10 m below it: no orbit of 10 m or more is clear
    free = (400.0, 420.0)
    fit = planner.fit_orbits(grid, [free, beside, close], 80.0, 10.0)
    assert fit.changed == (1, 2)
    assert fit.radii[0] == 80.0
    fitted = fit.radii[1]
    assert 60.0 <= fitted < 80.0
    # the fitted circle is clear by dense sampling; the next larger one the search tried is not
    assert _sampled_gap(grid, *beside, fitted) > 0.0
    assert _sampled_gap(grid, *beside, fitted + 80.0 / 16) == 0.0
    assert fit.radii[2] == 0.0, 'no clear orbit of at least 10 m: flown over'
    with pytest.raises(PlanningError) as err:
        planner.fit_orbits(grid, [free], 80.0, 0.0)
    assert err.value.code == PlanningCode.INVALID_INPUT
