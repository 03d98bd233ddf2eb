"""Re-planning in flight, the pure parts: a path with both ends fixed (tsp.solve_fixed_end),
the route from the vehicle over the targets left (planner.replan_route), obstacles given in
lat/lon (geo_obstacles). Clearance is checked with geometry written here, not the grid's."""
import itertools
import math
import random

import numpy as np
import pytest

from vlpa_planning import tsp
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.geo import LocalFrame, geodesic_distance_m
from vlpa_planning.geo_obstacles import circle_outline, contains, outline_latlon
from vlpa_planning.grid import ObstacleGrid
from vlpa_planning.planner import replan_route

HOME = (20.0, 20.0)
VEHICLE = (60.0, 150.0)
TARGETS = [(40.0, 170.0), (180.0, 40.0), (250.0, 150.0), (170.0, 260.0), (60.0, 240.0),
           (260.0, 260.0)]
# a wall between the vehicle and most targets, with a gap at its north end
NEW_OBSTACLE = [(110.0, 60.0), (130.0, 60.0), (130.0, 290.0), (110.0, 290.0)]


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segments_meet(p, q, a, b) -> bool:
    """Whether segments pq and ab share a point (touching counts)."""
    d1, d2 = _cross(a, b, p), _cross(a, b, q)
    d3, d4 = _cross(p, q, a), _cross(p, q, b)
    if ((d1 > 0) != (d2 > 0)) and d1 != 0 and d2 != 0 and \
            ((d3 > 0) != (d4 > 0)) and d3 != 0 and d4 != 0:
        return True

    def on(o, s, e):
        return _cross(o, s, e) == 0 and min(o[0], s[0]) <= e[0] <= max(o[0], s[0]) and \
            min(o[1], s[1]) <= e[1] <= max(o[1], s[1])
    return on(a, b, p) or on(a, b, q) or on(p, q, a) or on(p, q, b)


def inside(polygon, p) -> bool:
    """Ray casting to +x, independent of geo_obstacles.contains."""
    hits = 0
    for a, b in zip(polygon, polygon[1:] + polygon[:1]):
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
            hits += x > p[0]
    return hits % 2 == 1


def segment_clear(p, q, polygon) -> bool:
    return not inside(polygon, p) and not inside(polygon, q) and not any(
        segments_meet(p, q, a, b) for a, b in zip(polygon, polygon[1:] + polygon[:1]))


def grid_with(*polygons, margin=4.0):
    return ObstacleGrid.from_obstacles(300, 300, 5.0, polygons=list(polygons), margin_m=margin)


def path_cost(dist, order):
    nodes = [0] + [i + 1 for i in order] + [len(dist) - 1]
    return sum(dist[a, b] for a, b in zip(nodes, nodes[1:]))


@pytest.mark.parametrize('seed', range(6))
def test_a_path_with_both_ends_fixed_is_the_shortest_one(seed):
    rng = random.Random(seed)
    n = rng.randint(0, 7)
    pts = np.array([[rng.uniform(0, 100), rng.uniform(0, 100)] for _ in range(n + 2)])
    dist = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    result = tsp.solve_fixed_end(dist)
    assert sorted(result.order) == list(range(n))
    best = min(path_cost(dist, p) for p in itertools.permutations(range(n)))
    assert result.cost == pytest.approx(best) == pytest.approx(path_cost(dist, result.order))
    assert result.optimal


def test_the_heuristic_keeps_both_ends_on_many_targets():
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 1000, (42, 2))
    dist = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    result = tsp.solve_fixed_end(dist, 'ils', 0.05)
    assert result.method == 'ils' and sorted(result.order) == list(range(40))
    assert result.cost == pytest.approx(path_cost(dist, result.order))
    # no worse than visiting the targets by their index
    assert result.cost <= path_cost(dist, range(40))


def test_the_new_route_starts_at_the_vehicle_goes_home_and_skips_what_is_done():
    done = {0, 4}
    result = replan_route(VEHICLE, HOME, TARGETS, grid_with(NEW_OBSTACLE), True, skip=done)
    assert result.code == PlanningCode.SUCCESS, result.message
    assert sorted(result.order) == sorted(set(range(len(TARGETS))) - done)
    assert len(result.order) == len(set(result.order))
    assert result.path[0] == VEHICLE and result.path[-1] == HOME
    assert len(result.legs) == len(result.order) + 1
    for leg, i in zip(result.legs, result.order):
        assert leg[-1] == pytest.approx(TARGETS[i])
    for p, q in zip(result.path, result.path[1:]):
        assert segment_clear(p, q, NEW_OBSTACLE), (p, q)
    # the wall is in the way: the straight lines would cross it
    assert not segment_clear(VEHICLE, TARGETS[result.order[0]], NEW_OBSTACLE) or \
        not all(segment_clear(TARGETS[a], TARGETS[b], NEW_OBSTACLE)
                for a, b in zip(result.order, result.order[1:]))
    assert result.total_length == pytest.approx(sum(result.leg_lengths))


def test_a_mission_that_does_not_return_ends_at_its_last_target():
    result = replan_route(VEHICLE, HOME, TARGETS, grid_with(NEW_OBSTACLE), False, skip=[1])
    assert result.code == PlanningCode.SUCCESS, result.message
    assert len(result.legs) == len(result.order) == 5 and 1 not in result.order
    assert result.path[-1] == pytest.approx(TARGETS[result.order[-1]])
    for p, q in zip(result.path, result.path[1:]):
        assert segment_clear(p, q, NEW_OBSTACLE)


def test_with_every_target_done_the_route_is_the_leg_home_or_nothing():
    everything = range(len(TARGETS))
    home = replan_route(VEHICLE, HOME, TARGETS, grid_with(NEW_OBSTACLE), True, skip=everything)
    assert home.code == PlanningCode.SUCCESS and home.order == () and len(home.legs) == 1
    assert home.path[0] == VEHICLE and home.path[-1] == HOME
    none = replan_route(VEHICLE, HOME, TARGETS, grid_with(), False, skip=everything)
    assert none.code == PlanningCode.NO_VIAPOINTS_GIVEN


def test_what_cannot_be_flown_is_named_never_dropped():
    box = [(150.0, 0.0), (300.0, 0.0), (300.0, 100.0), (150.0, 100.0)]   # target 1 buried
    buried = replan_route(VEHICLE, HOME, TARGETS, grid_with(box), True)
    assert buried.code == PlanningCode.GOAL_OCCUPIED and '[1]' in buried.message
    walled = grid_with(*[[(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for x0, y0, x1, y1 in
                         ((200, 200, 300, 210), (200, 200, 210, 300))])   # target 5 cut off
    cut = replan_route(VEHICLE, HOME, TARGETS, walled, True)
    assert cut.code == PlanningCode.NO_VALID_PATH and 'target 5' in cut.message
    assert replan_route(VEHICLE, HOME, TARGETS, walled, True, skip=[5]).code == \
        PlanningCode.SUCCESS


def test_a_vehicle_in_an_obstacle_or_off_the_map_and_bad_skips_are_refused():
    occupied = replan_route((120.0, 150.0), HOME, TARGETS, grid_with(NEW_OBSTACLE), True)
    assert occupied.code == PlanningCode.START_OCCUPIED and 'the vehicle' in occupied.message
    off = replan_route((-5.0, 150.0), HOME, TARGETS, grid_with(), True)
    assert off.code == PlanningCode.OUTSIDE_MAP
    home_blocked = replan_route(VEHICLE, HOME, TARGETS, grid_with(
        [(0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0)]), True)
    assert home_blocked.code == PlanningCode.GOAL_OCCUPIED and 'home' in home_blocked.message
    with pytest.raises(PlanningError) as caught:
        replan_route(VEHICLE, HOME, TARGETS, grid_with(), True, skip=[6])
    assert caught.value.code == PlanningCode.INVALID_INPUT and '[6]' in caught.value.message


def test_a_circle_lies_inside_its_outline():
    centre, radius = (42.88, -85.41), 80.0
    outline = circle_outline(*centre, radius)
    frame = LocalFrame(*centre)
    ring = [frame.to_enu(lat, lon) for lat, lon in outline]
    for k in range(360):
        a = math.radians(k)
        assert inside(ring, (radius * 0.999 * math.sin(a), radius * 0.999 * math.cos(a)))
    assert all(radius <= geodesic_distance_m(*centre, *v) <= radius * 1.01 for v in outline)
    assert contains(ring, (0.0, 0.0)) and not contains(ring, (radius * 1.02, 0.0))


@pytest.mark.parametrize('lats, lons, radius, words', [
    ([], [], 0.0, 'no vertices'),
    ([42.0, 42.1], [-85.0], 0.0, '2 latitudes but 1 longitudes'),
    ([42.0, math.nan, 42.1], [-85.0, -85.1, -85.2], 0.0, 'vertex 1'),
    ([91.0], [-85.0], 10.0, 'vertex 0'),
    ([42.0, 42.1], [-85.0, -85.1], 0.0, 'needs 3 or more'),
    ([42.0, 42.1, 42.0], [-85.0, -85.1, -85.2], 5.0, 'a radius goes with one vertex'),
    ([42.0], [-85.0], 0.0, 'a circle needs a radius_m'),
    ([42.0], [-85.0], math.nan, 'a circle needs a radius_m')])
def test_a_bad_obstacle_says_what_is_wrong(lats, lons, radius, words):
    with pytest.raises(PlanningError) as caught:
        outline_latlon(lats, lons, radius, 'new obstacle 0')
    assert caught.value.code == PlanningCode.INVALID_INPUT
    assert 'new obstacle 0' in caught.value.message and words in caught.value.message
