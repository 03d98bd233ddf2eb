"""Planner API: routes, every failure code, relocation, determinism, OccupancyGrid form."""

import math

import numpy as np
import pytest

from vlpa_planning import planner, tsp
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.grid import FREE, OCCUPIED, UNKNOWN, ObstacleGrid, cell_px_for_metres

from test_search import assert_collision_free

MPP = (1.5, 1.47)
HOME = (51.2, 51.2)


def _lake_grid(margin_m=5.0):
    return ObstacleGrid.from_obstacles(512, 512, 5.0, discs=[(250, 250, 60), (400, 120, 30)],
                                       polygons=[[(60, 300), (200, 300), (200, 330), (60, 330)]],
                                       margin_m=margin_m, metres_per_px=MPP)


def _targets(seed, n):
    rng = np.random.default_rng(seed)
    grid = _lake_grid()
    pts = []
    while len(pts) < n:
        p = tuple(rng.random(2) * 500 + 6)
        if grid.is_free(*p):
            pts.append(p)
    return pts


@pytest.mark.parametrize('closed', [True, False])
def test_route_is_collision_free_and_visits_every_target(closed):
    grid = _lake_grid()
    targets = _targets(1, 25)
    r = planner.plan_route(HOME, targets, grid, closed)
    assert r.code == PlanningCode.SUCCESS, r.message
    assert sorted(r.order) == list(range(25))
    assert r.path[0] == HOME and (r.path[-1] == HOME) == closed
    for p in targets:
        assert p in r.path
    assert len(r.legs) == 25 + closed
    for leg in r.legs:
        assert_collision_free(grid, leg)
    assert r.total_length == pytest.approx(sum(r.leg_lengths))
    assert r.total_length == pytest.approx(
        sum(grid.ground_distance(a, b) for a, b in zip(r.path, r.path[1:])))


def test_order_is_optimal_on_small_obstacle_case_and_deterministic():
    grid = _lake_grid()
    targets = _targets(2, 7)
    a = planner.order_targets(HOME, targets, grid, True)
    b = planner.order_targets(HOME, targets, grid, True)
    assert a == b and a.optimal
    search = planner.search_for(grid)
    d = planner.distance_matrix(search, [HOME] + targets)
    _, best = tsp.brute_force(d, True)
    assert tsp.route_cost(d, a.order, True) == pytest.approx(best)
    # the legs returned are those refinement flies
    stops = [HOME] + [a.targets_px[i] for i in a.order] + [HOME]
    assert a.leg_lengths == pytest.approx([search.astar(p, q).length
                                           for p, q in zip(stops, stops[1:])])
    # A leg across the big lake is longer than the straight line.
    assert (d > np.array([[grid.ground_distance(p, q) for q in [HOME] + targets]
                          for p in [HOME] + targets]) + 1e-6).any()


def test_large_route_deterministic():
    grid = _lake_grid()
    targets = _targets(3, 40)
    a = planner.plan_route(HOME, targets, grid, False, time_budget_s=30.0)
    b = planner.plan_route(HOME, targets, grid, False, time_budget_s=30.0)
    assert a.code == PlanningCode.SUCCESS and a.method == 'ils'
    assert a.order == b.order and a.path == b.path


def test_no_viapoints():
    r = planner.plan_route(HOME, [], _lake_grid(), True)
    assert r.code == PlanningCode.NO_VIAPOINTS_GIVEN
    assert planner.refine_route(HOME, [], _lake_grid(), True).code == \
        PlanningCode.NO_VIAPOINTS_GIVEN


def test_outside_map():
    grid = _lake_grid()
    r = planner.order_targets(HOME, [(100, 100), (600, 10)], grid, True)
    assert r.code == PlanningCode.OUTSIDE_MAP and '[1]' in r.message
    assert planner.order_targets((-1, 5), [(100, 100)], grid, True).code == \
        PlanningCode.OUTSIDE_MAP
    assert planner.plan_leg(grid, HOME, (512, 3)).code == PlanningCode.OUTSIDE_MAP


def test_start_occupied():
    grid = _lake_grid()
    assert planner.plan_route((250, 250), [(100, 100)], grid, True).code == \
        PlanningCode.START_OCCUPIED
    assert planner.plan_leg(grid, (250, 250), (100, 100)).code == PlanningCode.START_OCCUPIED


def test_goal_relocated_within_tolerance_else_goal_occupied():
    grid = _lake_grid()
    edge = (400, 120 + 30 + 2)  # just inside the inflated small lake
    assert not grid.is_free(*edge)
    r = planner.plan_route(HOME, [(100, 100), edge], grid, False)
    assert r.code == PlanningCode.SUCCESS
    assert any('target 1' in w and 'moved' in w for w in r.warnings)
    moved = r.targets_px[r.order.index(1)]
    assert grid.is_free(*moved) and grid.ground_distance(edge, moved) <= 2 * grid.step_lengths()[2]
    centre = planner.plan_route(HOME, [(100, 100), (250, 250)], grid, False)
    assert centre.code == PlanningCode.GOAL_OCCUPIED and '[1]' in centre.message
    wide = planner.plan_route(HOME, [(250, 250)], grid, False, goal_tolerance=200.0)
    assert wide.code == PlanningCode.SUCCESS and wide.warnings


def test_no_valid_path_names_the_target():
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True
    grid = ObstacleGrid(occ, 5.0, 100, 100)
    r = planner.order_targets((10, 10), [(20, 20), (80, 80), (30, 90)], grid, True)
    assert r.code == PlanningCode.NO_VALID_PATH and '[1]' in r.message
    ref = planner.refine_route((10, 10), [(20, 20), (80, 80)], grid, False)
    assert ref.code == PlanningCode.NO_VALID_PATH and not ref.legs
    assert ref.message == 'no collision-free path to target 1'
    # a visiting order is named by the caller's indices, as the scene numbers its targets
    named = planner.refine_route((10, 10), [(80, 80), (20, 20)], grid, True, target_ids=(4, 2))
    assert named.message == 'no collision-free path to target 4, target 2'
    with pytest.raises(PlanningError) as info:
        planner.refine_route((10, 10), [(20, 20)], grid, True, target_ids=(0, 1))
    assert info.value.code == PlanningCode.INVALID_INPUT
    assert planner.plan_leg(grid, (10, 10), (80, 80)).code == PlanningCode.NO_VALID_PATH


def test_plan_leg_goes_around():
    grid = _lake_grid()
    leg = planner.plan_leg(grid, (150, 150), (350, 350))
    assert leg.code == PlanningCode.SUCCESS and len(leg.points) > 2
    assert leg.length > grid.ground_distance((150, 150), (350, 350))
    assert_collision_free(grid, leg.points)


def test_grid_rasterisation_and_margin():
    plain = ObstacleGrid.from_obstacles(100, 100, 5.0, discs=[(50, 50, 10)])
    wide = ObstacleGrid.from_obstacles(100, 100, 5.0, discs=[(50, 50, 10)], margin_m=6.0,
                                       metres_per_px=(1.5, 1.5))
    assert plain.occupied.shape == (20, 20)
    assert plain.occupied[10, 10] and not plain.occupied[10, 12]
    assert wide.occupied[10, 12] and not wide.occupied[10, 13]
    mask = np.zeros((100, 100), bool)
    mask[0:3, 0:3] = True
    g = ObstacleGrid.from_obstacles(100, 100, 5.0, masks=[mask],
                                    polygons=[[(60, 60), (90, 60), (90, 90)]])
    assert g.occupied[0, 0] and not g.occupied[0, 1]
    assert g.occupied[15, 17] and not g.occupied[17, 13]
    assert cell_px_for_metres(7.5, (1.5, 1.47)) == pytest.approx(5.0)


def test_occupancy_grid_is_map_frame():
    grid = ObstacleGrid.from_obstacles(512, 512, 5.0, discs=[(400, 100, 30)],
                                       metres_per_px=MPP)
    og = grid.to_occupancy_grid(HOME)
    assert og.resolution_m == pytest.approx(5.0 * 1.47)
    data = og.data.reshape(og.height, og.width)
    assert set(np.unique(data)) <= {FREE, OCCUPIED, UNKNOWN}
    # The lake centre: east (400 - 51.2) px, north (51.2 - 100) px of home.
    e, n = (400 - HOME[0]) * MPP[0], (HOME[1] - 100) * MPP[1]
    col = math.floor((e - og.origin_x_m) / og.resolution_m)
    row = math.floor((n - og.origin_y_m) / og.resolution_m)
    assert data[row, col] == OCCUPIED
    assert og.origin_x_m == pytest.approx(-HOME[0] * MPP[0])
    assert og.origin_y_m == pytest.approx(-(512 - HOME[1]) * MPP[1])
    # Row 0 of the message is the south edge: the image's bottom row, free here.
    assert data[0, og.width // 2] == FREE
