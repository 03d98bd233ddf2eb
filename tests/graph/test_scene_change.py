"""What a new Scene of a mission in flight changes in the route flown
(vlpa_bringup.replanning.scene_change), and the re-plan of that change, without a graph."""
import copy

import pytest
from builtin_interfaces.msg import Time
from vlpa_interfaces.msg import ErrorCode, Scene
from vlpa_planning.conversions import error, georef_to_msg, pointed_object
from vlpa_planning.geo import GeoReference, LocalFrame

from graph.test_replanning import GEOREF, GRID, TARGETS_PX, VEHICLE_PX, route
from vlpa_bringup.replanning import SAME_OBSTACLE_M, replan, scene_change

LAKE_PX = [(280.0, 280.0), (340.0, 280.0), (340.0, 340.0), (280.0, 340.0)]
MATCH_M = 25.0


def lake(shift_m=0.0, label='lake', georef=GEOREF):
    """The lake, `shift_m` east, in `georef`'s pixels."""
    frame = LocalFrame(*GEOREF.pixel_to_latlon(0.0, 0.0))

    def moved(p):
        east, north = frame.to_enu(*GEOREF.pixel_to_latlon(*p))
        return georef.latlon_to_pixel(*frame.to_latlon(east + shift_m, north))
    region = [moved(p) for p in LAKE_PX]
    return pointed_object(label, *moved((310.0, 310.0)), georef, region=region)


def flown():
    """The route flown: four buildings, the lake."""
    old = route()
    old.obstacles.append(lake())
    return old


def scene_of(old, georef=GEOREF) -> Scene:
    """A scene saying what `old` says, in `georef`'s pixels."""
    def moved(obj):
        obj = copy.deepcopy(obj)
        obj.x, obj.y = georef.latlon_to_pixel(obj.latitude, obj.longitude)
        for p in obj.region.points:
            p.x, p.y = georef.latlon_to_pixel(*GEOREF.pixel_to_latlon(p.x, p.y))
        return obj
    return Scene(mission_id=old.mission_id, georef=georef_to_msg(georef), home=old.home,
                 targets=[moved(t) for t in old.targets],
                 obstacles=[moved(o) for o in old.obstacles], error=error())


def vertices(obstacle) -> list[float]:
    return [v for p in obstacle.region.points for v in (p.x, p.y)]


def shifted(target, east_m):
    frame = LocalFrame(target.latitude, target.longitude)
    moved = copy.deepcopy(target)
    moved.latitude, moved.longitude = frame.to_latlon(east_m, 0.0)
    moved.x, moved.y = GEOREF.latlon_to_pixel(moved.latitude, moved.longitude)
    return moved


def test_a_scene_that_says_what_the_route_says_changes_nothing_in_any_pixels():
    old = flown()
    same = scene_change(scene_of(old), old, [0], MATCH_M)
    assert not same and same.describe(4) == 'nothing new'
    wider = GeoReference(42.8885, -85.4275, 42.8735, -85.4103, 700, 640)   # the area, around
    assert not scene_change(scene_of(old, wider), old, [0], MATCH_M)


def test_an_obstacle_is_new_unless_its_outline_is_the_routes():
    old = flown()
    scene = scene_of(old)
    scene.obstacles = [lake(0.4 * SAME_OBSTACLE_M), lake(2.0 * SAME_OBSTACLE_M),
                       lake(label='forest')]
    change = scene_change(scene, old, [], MATCH_M)
    assert [o.label for o in change.obstacles] == ['lake', 'forest']
    moved = change.obstacles[0]
    assert vertices(moved) == pytest.approx(vertices(lake(2.0 * SAME_OBSTACLE_M)), abs=1e-3)
    assert not change.dropped and not change.added
    assert change.describe(4) == '2 new obstacle(s) (forest, lake)'


def test_the_new_obstacle_comes_in_the_routes_pixels_from_a_scene_of_another_tile():
    old = flown()
    other = GeoReference(42.8885, -85.4275, 42.8735, -85.4103, 700, 640)
    scene = scene_of(old, other)
    crane = lake(30.0, 'crane', other)
    scene.obstacles.append(crane)
    [new] = scene_change(scene, old, [], MATCH_M).obstacles
    assert vertices(new) == pytest.approx(vertices(lake(30.0, 'crane')), abs=1e-3)
    assert (new.latitude, new.longitude) == pytest.approx((crane.latitude, crane.longitude),
                                                          abs=1e-9)


def test_targets_gone_are_dropped_unless_done_and_new_ones_are_added_or_named_off_the_tile():
    old = flown()
    scene = scene_of(old)
    lat, lon = GEOREF.pixel_to_latlon(250.0, 250.0)
    off = pointed_object('building', 0.0, 0.0, None)
    off.latitude, off.longitude = GEOREF.pixel_to_latlon(-100.0, 250.0)
    scene.targets = [shifted(scene.targets[1], 0.8 * MATCH_M), scene.targets[3],
                     pointed_object('building', 250.0, 250.0, GEOREF), off]
    change = scene_change(scene, old, [0], MATCH_M)
    assert change.dropped == [2], 'target 0 is done, target 1 moved within the match'
    [added] = change.added
    assert (added.x, added.y) == pytest.approx((250.0, 250.0))
    assert change.outside == [f'building at ({off.latitude:.6f}, {off.longitude:.6f})']
    said = change.describe(len(old.targets))
    assert 'targets [2] gone (dropped)' in said and \
        f'new targets [4] (building at ({lat:.6f}, {lon:.6f}))' in said and \
        'off the mission\'s tile, not visited' in said, said


def test_a_target_is_one_of_the_routes_one_to_one_and_only_of_its_label():
    old = flown()
    scene = scene_of(old)
    near = shifted(scene.targets[1], 10.0)
    car = copy.deepcopy(scene.targets[3])
    car.label = 'car'
    scene.targets = scene.targets[:3] + [near, car]   # two near target 1; target 3 a car now
    change = scene_change(scene, old, [], MATCH_M)
    assert change.dropped == [3]
    assert [t.label for t in change.added] == ['building', 'car']
    assert [t.x for t in change.added] == pytest.approx([near.x, car.x])
    scene.targets = scene.targets[:1] + [near] + scene.targets[2:3]
    assert scene_change(scene, old, [], MATCH_M).dropped == [3]
    tighter = scene_change(scene, old, [], 5.0)
    assert tighter.dropped == [1, 3] and len(tighter.added) == 1, '10 m off is another target'


def test_the_change_re_planned_flies_the_new_target_around_the_new_obstacle_and_stays_put():
    old = flown()
    scene = scene_of(old)
    crane = pointed_object('crane', 350.0, 112.0, GEOREF, region=[
        (335.0, 60.0), (365.0, 60.0), (365.0, 250.0), (335.0, 250.0)])
    scene.obstacles.append(crane)
    scene.targets = scene.targets[:2] + scene.targets[3:] + [
        pointed_object('building', 250.0, 250.0, GEOREF)]
    change = scene_change(scene, old, [0], MATCH_M)
    new = replan(old, [0], change.dropped, [], GEOREF.pixel_to_latlon(*VEHICLE_PX), 'm2',
                 Time(), **GRID, change=change)
    assert new.error.code == ErrorCode.SUCCESS, new.error.message
    assert sorted(new.order) == [1, 3, 4] and len(new.targets) == 5
    assert [(t.x, t.y) for t in new.targets[:4]] == TARGETS_PX
    assert new.obstacles[-1].label == 'crane' and len(new.obstacles) == 2
    assert '[2] dropped, [4] new, 1 new obstacle(s)' in new.warnings[-1], new.warnings
    assert not scene_change(scene, new, [0], MATCH_M), 'the re-planned route has it all'


def test_a_new_obstacle_known_by_its_point_only_holding_the_vehicle_is_start_occupied():
    old = flown()
    scene = scene_of(old)
    scene.obstacles.append(pointed_object('tree', VEHICLE_PX[0] + 5.0, VEHICLE_PX[1], GEOREF))
    change = scene_change(scene, old, [0], MATCH_M)
    new = replan(old, [0], change.dropped, [], GEOREF.pixel_to_latlon(*VEHICLE_PX), 'm2',
                 Time(), **GRID, change=change)
    assert new.error.code == ErrorCode.START_OCCUPIED and 'new obstacle 0 (tree)' in \
        new.error.message, new.error.message
