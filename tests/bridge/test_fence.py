"""Obstacles as fence exclusion zones (vlpa_bridge.fence), judged by this file's own geometry:
a winding-number point-in-polygon and a segment crossing test, on the ground-truth lakes of
vlpa_perception.synthetic.make_tile, mapped to WGS-84 through the tile's GeoReference."""

import math

import cv2
import numpy as np
import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.fence import Obstacle, exclusion_zones, rally_at_home
from vlpa_bridge.mission import FenceCircle, Geofence
from vlpa_perception.synthetic import make_tile
from vlpa_planning.errors import PlanningCode
from vlpa_planning.geo import GeoReference, geodesic_distance_m
from vlpa_planning.grid import ObstacleGrid
from vlpa_planning.planner import fit_orbits, plan_route

GEOREF = GeoReference(42.8845, -85.4235, 42.8775, -85.4143, 512, 512)
LAKE_SEEDS = [1, 2, 3, 6, 7, 8, 9]   # make_tile seeds that draw a lake


def latlon(x: float, y: float) -> tuple[float, float]:
    return GEOREF.pixel_to_latlon(float(x), float(y))


def winding(point, polygon) -> int:
    """The winding number of `polygon` (lat, lon vertices) around `point`, in lat/lon."""
    (py, px), number = point, 0
    for (ay, ax), (by, bx) in zip(polygon, polygon[1:] + polygon[:1]):
        side = (bx - ax) * (py - ay) - (px - ax) * (by - ay)
        if ay <= py < by and side > 0:
            number += 1
        elif by <= py < ay and side < 0:
            number -= 1
    return number


def covered(point, polygon, tolerance_deg: float = 1e-8) -> bool:
    """Inside the polygon, or on its boundary (within ~1 mm: a vertex it kept)."""
    if winding(point, polygon):
        return True
    for a, b in zip(polygon, polygon[1:] + polygon[:1]):
        d = np.subtract(b, a)
        t = np.clip(np.dot(np.subtract(point, a), d) / max(np.dot(d, d), 1e-30), 0.0, 1.0)
        if np.hypot(*(np.subtract(point, a) - t * d)) < tolerance_deg:
            return True
    return False


def crosses(p, q, polygon) -> bool:
    """Whether segment p-q (lat, lon) touches the polygon: an end inside, or an edge crossed."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if winding(p, polygon) or winding(q, polygon):
        return True
    for a, b in zip(polygon, polygon[1:] + polygon[:1]):
        if orient(p, q, a) * orient(p, q, b) <= 0 and orient(a, b, p) * orient(a, b, q) <= 0:
            return True
    return False


def area(polygon) -> float:
    return abs(sum(a[0] * b[1] - b[0] * a[1]
                   for a, b in zip(polygon, polygon[1:] + polygon[:1]))) / 2


def mission_through(*pixels, **options):
    """A closed mission from home at pixel (6, 6) through `pixels` (waypoints)."""
    home = latlon(6, 6)
    route = [home, *(latlon(*p) for p in pixels), home]
    return build_mission(home, route, [], MissionOptions(**options))


def legs(mission):
    points = [(mission.home_lat, mission.home_lon)] + \
        [(item.lat, item.lon) for item in mission.items if item.frame != 2]
    return list(zip(points, points[1:]))


@pytest.mark.parametrize('seed', LAKE_SEEDS)
def test_an_exclusion_covers_its_ground_truth_lake(seed):
    _, truth = make_tile(seed)
    lake = truth.lakes[0]
    assert len(lake) > 12
    mission = mission_through((506, 6), (506, 506), (6, 506))
    zones = exclusion_zones([Obstacle('lake', tuple(latlon(x, y) for x, y in lake))], mission,
                            max_vertices=12)
    assert zones.warnings == ()
    (zone,) = zones.zones
    assert isinstance(zone, Geofence) and not zone.inclusion
    assert 3 <= len(zone.polygon) <= 12
    polygon = list(zone.polygon)
    # the outline, densely along its edges, and every pixel centre inside it
    outline = [(float(x), float(y)) for x, y in lake]
    samples = [(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
               for a, b in zip(outline, outline[1:] + outline[:1])
               for t in np.linspace(0.0, 1.0, 21)]
    mask = np.zeros((512, 512), np.uint8)
    cv2.fillPoly(mask, [lake], 1)
    ys, xs = np.nonzero(mask)
    lake_latlon = [latlon(*p) for p in outline]
    inside = [(x, y) for x, y in zip(xs, ys) if winding(latlon(x, y), lake_latlon)]
    assert len(inside) > 0.9 * len(xs)
    missed = [p for p in samples + inside if not covered(latlon(*p), polygon)]
    assert missed == []
    # outward, but not much: at most 15 % more than the lake
    assert area(lake_latlon) < area(polygon) < 1.15 * area(lake_latlon)
    for p, q in legs(mission):
        assert not crosses(p, q, polygon)


def test_a_zone_stops_growing_before_the_flight_path():
    # a C-shaped obstacle whose bay the mission flies into: its convex hull would cover the
    # waypoint in the bay, so the zone keeps the bay, over its cap, and says so
    c_shape = [(100, 100), (300, 100), (300, 140), (160, 140), (160, 260), (300, 260),
               (300, 300), (100, 300)]
    outline = tuple(latlon(x, y) for x, y in c_shape)
    mission = mission_through((400, 20), (400, 200), (230, 200), (400, 200), (400, 20))
    zones = exclusion_zones([Obstacle('lake', outline)], mission, max_vertices=4)
    (zone,) = zones.zones
    assert len(zone.polygon) > 4
    assert len(zones.warnings) == 1 and 'obstacle 0 (lake)' in zones.warnings[0]
    assert 'over the cap of 4' in zones.warnings[0]
    for p, q in legs(mission):
        assert not crosses(p, q, list(zone.polygon))
    edges = zip(c_shape, c_shape[1:] + c_shape[:1])
    assert all(covered(latlon(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])),
                       list(zone.polygon)) for a, b in edges for t in np.linspace(0, 1, 41))
    # with the bay left unflown, the same obstacle goes down to its cap
    free = exclusion_zones([Obstacle('lake', outline)],
                           mission_through((400, 20), (400, 200), (400, 20)), max_vertices=4)
    assert len(free.zones[0].polygon) <= 4 and free.warnings == ()


def test_a_leg_into_an_obstacle_is_refused():
    square = tuple(latlon(x, y) for x, y in ((200, 200), (300, 200), (300, 300), (200, 300)))
    mission = mission_through((400, 250), (100, 250))
    with pytest.raises(BridgeError) as refused:
        exclusion_zones([Obstacle('lake', square)], mission, 12)
    assert refused.value.code == BridgeCode.LIMIT_VIOLATION
    assert 'the leg from row 2 to row 3 enters obstacle 0 (lake)' in refused.value.message


def test_a_point_obstacle_is_a_circle_and_orbits_count():
    centre = latlon(250, 250)
    circle = Obstacle('tower', centre=centre, radius_m=40.3)
    zones = exclusion_zones([circle], mission_through((400, 250)), 12)
    assert zones.zones == (FenceCircle(*centre, 41.0),)
    # an orbit whose circle reaches the zone: refused, though its centre is outside
    target = latlon(250, 200)
    gap = geodesic_distance_m(*centre, *target)   # ~ 73 m
    home = latlon(20, 20)
    orbit = build_mission(home, [home, target, home], [1], MissionOptions(
        fly_around=True, orbit_radius_m=gap - 20.0))
    with pytest.raises(BridgeError) as refused:
        exclusion_zones([circle], orbit, 12)
    assert 'the orbit of row 2 enters obstacle 0 (tower)' in refused.value.message
    wide = build_mission(home, [home, target, home], [1], MissionOptions(
        fly_around=True, orbit_radius_m=gap - 45.0))
    assert exclusion_zones([circle], wide, 12).zones == (FenceCircle(*centre, 41.0),)


def test_the_vehicle_limit_lowers_the_cap_then_leaves_the_farthest_zones_off():
    lakes = [make_tile(seed)[1].lakes[0] for seed in (1, 2, 3)]
    obstacles = [Obstacle('lake', tuple(latlon(x, y) for x, y in lake)) for lake in lakes]
    mission = mission_through((506, 6), (506, 506), (6, 506))
    roomy = exclusion_zones(obstacles, mission, 12, max_items=64, inclusion_items=4)
    assert 4 + sum(len(z.polygon) for z in roomy.zones) <= 64
    tight = exclusion_zones(obstacles, mission, 12, max_items=4 + 3 * 6, inclusion_items=4)
    assert [len(z.polygon) <= 6 for z in tight.zones] == [True] * 3
    assert sum(len(z.polygon) for z in tight.zones) <= 18
    full = exclusion_zones(obstacles, mission, 12, max_items=4 + 8, inclusion_items=4)
    assert 4 + sum(len(z.polygon) for z in full.zones) <= 12 and 1 <= len(full.zones) < 3
    assert any('left off the on-board fence: the vehicle keeps 12 fence items' in w
               for w in full.warnings)
    # the zones kept are the nearest to the flight path (pixel geometry of the test's own)
    flown = [np.array(p, float) for p in ((506, 6), (506, 506), (6, 506))]

    def gap(lake):
        def across(u, v):  # the z of the 2-D cross product, each row of v
            return u[0] * v[:, 1] - u[1] * v[:, 0]
        return min(np.min(np.abs(across(b - a, lake - a)) / np.linalg.norm(b - a))
                   for a, b in zip(flown, flown[1:]))

    def lake_of(zone):
        centre = np.mean(zone.polygon, axis=0)
        return min(range(3), key=lambda k: np.linalg.norm(
            np.mean([latlon(x, y) for x, y in lakes[k]], axis=0) - centre))
    kept = {lake_of(z) for z in full.zones}
    assert max(gap(lakes[k].astype(float)) for k in kept) <= \
        min(gap(lakes[k].astype(float)) for k in set(range(3)) - kept)


def test_a_replanned_mission_is_not_judged_by_its_takeoff_leg():
    # re-planned in flight: row 1 (take-off at home) is never flown on to row 2
    square = tuple(latlon(x, y) for x, y in ((100, 100), (200, 100), (200, 200), (100, 200)))
    mission = mission_through((300, 300), (300, 20))
    with pytest.raises(BridgeError):
        exclusion_zones([Obstacle('lake', square)], mission, 12)
    zones = exclusion_zones([Obstacle('lake', square)], mission, 12, first_leg=False)
    assert zones.zones == (Geofence(square, inclusion=False),)


def test_bad_obstacles_and_caps_are_invalid_input():
    mission = mission_through((400, 250))
    for obstacles, cap in (([Obstacle('x', ((math.nan, 0.0),) * 3)], 12),
                           ([Obstacle('x', centre=latlon(300, 300))], 12),
                           ([], 2)):
        with pytest.raises(BridgeError) as refused:
            exclusion_zones(obstacles, mission, cap)
        assert refused.value.code == BridgeCode.INVALID_INPUT


def test_the_rally_point_is_home_at_whole_metres():
    mission = mission_through((400, 250))
    point = rally_at_home(mission, 59.6)
    assert (point.lat, point.lon, point.alt) == (mission.home_lat, mission.home_lon, 60.0)


@pytest.mark.parametrize('seed', LAKE_SEEDS[:4])
def test_routes_the_planner_makes_keep_clear_of_their_zones(seed):
    """The A* planner's own routes around make_tile's lakes (5 m margin, 30 m orbits fitted as
    the astar node fits them) are never refused and never reach a zone."""
    _, truth = make_tile(seed)
    lakes = [[(float(x), float(y)) for x, y in lake] for lake in truth.lakes]
    grid = ObstacleGrid.from_obstacles(512, 512, cell_px=5.0, polygons=lakes, margin_m=5.0,
                                       metres_per_px=GEOREF.metres_per_pixel())
    home = (51.2, 51.2)
    planned = plan_route(home, [b.centre for b in truth.buildings], grid, closed=True)
    assert planned.code == PlanningCode.SUCCESS, planned.message
    radii = fit_orbits(grid, planned.targets_px, 30.0, 10.0).radii
    path, targets = [home], []
    for leg in planned.legs:
        path += leg[1:]
        targets.append(len(path) - 1)
    route = [latlon(*p) for p in path]
    mission = build_mission(route[0], route, targets[:-1], MissionOptions(
        fly_around=True, orbit_radius_m=30.0), radii)
    zones = exclusion_zones([Obstacle('lake', tuple(latlon(*p) for p in lake))
                             for lake in lakes], mission, 12)
    assert zones.warnings == ()
    for zone in zones.zones:
        assert len(zone.polygon) <= 12
        for p, q in legs(mission):
            assert not crosses(p, q, list(zone.polygon))
