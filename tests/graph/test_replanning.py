"""The mission node's re-planning between messages and the planner (vlpa_bringup.replanning),
without a graph: what the new Route carries, and the codes of what cannot be re-planned."""
import math
import re

import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import NavSatFix, NavSatStatus
from vlpa_interfaces.msg import ErrorCode, GeoObstacle, MissionOptions, Route
from vlpa_planning.conversions import (error, fill_route_geometry, georef_to_msg,
                                       path_to_latlon, pointed_object)
from vlpa_planning.geo import GeoReference

from vlpa_bringup.replanning import replan, vehicle_position

GEOREF = GeoReference(42.8845, -85.4235, 42.8775, -85.4143, 512, 512)
HOME_PX = (51.2, 51.2)
TARGETS_PX = [(150.0, 100.0), (420.0, 120.0), (430.0, 400.0), (150.0, 420.0)]
VEHICLE_PX = (217.5, 105.0)
GRID = dict(cell_px=5.0, margin_m=5.0, obstacle_radius_px=28.0)


def route(closed=True, sorties=(0,)) -> Route:
    lat, lon = GEOREF.pixel_to_latlon(*HOME_PX)
    msg = Route(mission_id='m1', georef=georef_to_msg(GEOREF),
                home=NavSatFix(latitude=lat, longitude=lon, altitude=math.nan),
                targets=[pointed_object('building', x, y, GEOREF) for x, y in TARGETS_PX],
                order=[0, 1, 2, 3], closed=closed, output_dir='/tmp/vlpa_out/m1',
                options=MissionOptions(altitude_m=60.0, return_home=closed), error=error())
    legs = []
    for first, end in zip(sorties, list(sorties[1:]) + [len(TARGETS_PX)]):
        stops = [HOME_PX] + TARGETS_PX[first:end] + ([HOME_PX] if closed else [])
        legs.extend(zip(stops, stops[1:]))
    fill_route_geometry(msg, legs, GEOREF, sorties)
    return msg


def circle(p, radius_m=40.0) -> GeoObstacle:
    lat, lon = GEOREF.pixel_to_latlon(*p)
    return GeoObstacle(label='crane', latitudes=[lat], longitudes=[lon], radius_m=radius_m)


def run(old, done=(), drop=(), obstacles=(), at=VEHICLE_PX) -> Route:
    return replan(old, list(done), list(drop), list(obstacles), GEOREF.pixel_to_latlon(*at),
                  'm2', Time(), **GRID)


def test_the_new_route_flies_from_the_vehicle_what_is_left_and_keeps_everything_else():
    old = route()
    new = run(old, done=[0], obstacles=[circle((320.0, 115.0))])
    assert new.error.code == ErrorCode.SUCCESS, new.error.message
    assert (new.mission_id, new.replanned_from) == ('m2', 'm1')
    assert sorted(new.order) == [1, 2, 3] and new.closed
    assert [(t.x, t.y) for t in new.targets] == TARGETS_PX   # same targets, same indices
    assert len(new.obstacles) == len(old.obstacles) + 1 and new.obstacles[-1].label == 'crane'
    assert len(new.obstacles[-1].region.points) == 32
    points = path_to_latlon(new.path, (old.home.latitude, old.home.longitude))
    assert points[0] == pytest.approx(GEOREF.pixel_to_latlon(*VEHICLE_PX), abs=1e-9)
    assert points[-1] == pytest.approx((old.home.latitude, old.home.longitude), abs=1e-9)
    assert len(new.leg_lengths_m) == 4 and list(new.sortie_starts) == [0]
    assert new.output_dir == '/tmp/vlpa_out/m1/replan_m2'
    assert 'targets [0] done' in new.warnings[-1]
    assert list(old.order) == [0, 1, 2, 3] and len(old.obstacles) == 0, 'the old route stays'


def test_an_orbit_the_new_obstacle_crosses_is_flown_smaller_and_named():
    old = route()
    old.options.fly_around, old.options.orbit_radius_m = True, 30.0
    near = (TARGETS_PX[2][0], TARGETS_PX[2][1] - 25.0)   # 25 px: ~34 m north of target 2
    new = run(old, done=[0], obstacles=[circle(near, 12.0)])
    assert new.error.code == ErrorCode.SUCCESS, new.error.message
    [warning] = [w for w in new.warnings if 'orbit' in w]
    assert warning.startswith('target 2 ') and 'its 30 m orbit would cross' in warning
    radii = dict(zip(new.order, new.orbit_radii_m))
    assert 0.0 <= radii[2] < 30.0 and all(radii[i] == 30.0 for i in radii if i != 2)


def test_targets_left_out_before_stay_out_and_an_open_mission_ends_at_its_last_target():
    first = run(route(closed=False), drop=[2])
    assert first.error.code == ErrorCode.SUCCESS, first.error.message
    assert sorted(first.order) == [0, 1, 3] and not first.closed
    assert len(first.leg_lengths_m) == 3
    again = run(first, done=[0])
    assert sorted(again.order) == [1, 3], 'target 2 stays dropped, target 0 done'


@pytest.mark.parametrize('change, code, words', [
    (dict(obstacles=[circle(VEHICLE_PX)]), ErrorCode.START_OCCUPIED,
     'is inside new obstacle 0 (crane)'),
    (dict(obstacles=[GeoObstacle(latitudes=[42.88, 42.881], longitudes=[-85.42, -85.421])]),
     ErrorCode.INVALID_INPUT, 'new obstacle 0 (obstacle): 2 vertices'),
    (dict(obstacles=[circle(TARGETS_PX[2], 80.0)]), ErrorCode.GOAL_OCCUPIED, '[2]'),
    (dict(at=(30000.0, 30000.0)), ErrorCode.OUTSIDE_MAP, 'more than 16000000'),
    (dict(drop=[4]), ErrorCode.INVALID_INPUT, '[4]')])
def test_what_cannot_be_re_planned_says_why(change, code, words):
    new = run(route(), **change)
    assert new.error.code == code and words in new.error.message, new.error.message
    assert not new.order


def test_a_vehicle_off_the_tile_flies_in_from_where_it_is():
    """The grid reaches the vehicle 120 px (about 160 m) east of the tile; the new mission
    starts there, and the note says the leg crosses ground the image does not show."""
    new = run(route(), done=[0, 1], at=(632.0, 380.0))
    assert new.error.code == ErrorCode.SUCCESS, new.error.message
    [note] = [w for w in new.warnings if 'off the image' in w]
    metres = float(re.match(r'the vehicle is (\d+) m off the image', note).group(1))
    assert metres == pytest.approx(120 * GEOREF.metres_per_pixel()[0], abs=1.0)
    assert 'extended' in note
    home = (new.home.latitude, new.home.longitude)
    start = path_to_latlon(new.path, home)[0]
    assert start == pytest.approx(GEOREF.pixel_to_latlon(632.0, 380.0), abs=1e-9)
    assert sorted(new.order) == [2, 3]


def test_of_several_sorties_the_one_flown_is_re_planned_and_the_others_stay():
    old = route(sorties=(0, 2))
    old.options.max_flight_m = 2500.0
    second = replan(old, [2], [], [], GEOREF.pixel_to_latlon(*TARGETS_PX[2]), 'm2', Time(),
                    **GRID, next_target=3, flown_m=1900.0)
    assert second.error.code == ErrorCode.SUCCESS, second.error.message
    assert list(second.order) == [3] and list(second.sortie_starts) == [0] and second.closed
    assert 'sortie 2 of 2 re-planned, the others unchanged' in second.warnings[-2]
    assert 'past the flight limit of 2500 m' in second.warnings[-1]
    first = run(old, done=[0])   # next_target unknown: the sortie of the last target done
    assert first.error.code == ErrorCode.SUCCESS, first.error.message
    assert list(first.order) == [1] and 'sortie 1 of 2' in first.warnings[-1]
    unknown = run(old)
    assert unknown.error.code == ErrorCode.NOT_READY and '2 sorties' in unknown.error.message


def test_a_vehicle_without_a_fix_has_no_position():
    with pytest.raises(Exception) as caught:
        vehicle_position(None)
    assert caught.value.code == ErrorCode.NOT_READY
    fix = NavSatFix(latitude=42.88, longitude=-85.41)
    fix.status.status = NavSatStatus.STATUS_NO_FIX
    with pytest.raises(Exception) as caught:
        vehicle_position(fix)
    assert 'no position fix' in caught.value.message
    fix.status.status = NavSatStatus.STATUS_FIX
    assert vehicle_position(fix) == (42.88, -85.41)
