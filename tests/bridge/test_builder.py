"""Mission building: structure per instruction, explicit frames, limits as errors."""

import math
from dataclasses import replace

import pytest
from geographiclib.geodesic import Geodesic

from vlpa_bridge.builder import (ORBIT_WAYPOINTS_PER_TURN, MissionOptions, build_mission,
                                 geofence_from_bounds, validate_mission)
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.mission import (MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TURNS,
                                 MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF,
                                 MAV_CMD_NAV_WAYPOINT, Mission, MissionItem)

from bridge_helpers import HOME

TARGET_A = (HOME[0] - 0.001, HOME[1] + 0.001)
VIA = (HOME[0] - 0.0015, HOME[1] + 0.002)
TARGET_B = (HOME[0] - 0.002, HOME[1] + 0.003)
ROUTE = [HOME, TARGET_A, VIA, TARGET_B, HOME]


def commands(mission):
    return [item.command for item in mission.items]


def test_fly_around_return_and_land():
    options = MissionOptions(home_alt_amsl_m=259.0, fly_around=True, orbit_radius_m=25.0,
                             orbit_turns=2.0)
    mission = build_mission(HOME, ROUTE, [1, 3], options)
    assert commands(mission) == [MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LOITER_TURNS,
                                 MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TURNS,
                                 MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND]
    takeoff, orbit_a, via, orbit_b, back_home, land = mission.items
    assert (takeoff.lat, takeoff.lon, takeoff.alt, takeoff.frame) == (*HOME, 100.0, 3)
    assert orbit_a.params[:3] == (2.0, 0.0, 25.0) and (orbit_a.lat, orbit_a.lon) == TARGET_A
    assert (via.lat, via.lon, via.alt) == (*VIA, 100.0)
    assert (orbit_b.lat, orbit_b.lon) == TARGET_B
    assert (back_home.lat, back_home.lon) == HOME
    assert (land.lat, land.lon, land.alt, land.frame) == (*HOME, 0.0, 3)
    assert (mission.home_lat, mission.home_lon, mission.home_alt_amsl) == (*HOME, 259.0)
    assert all(math.isnan(item.params[3]) for item in (takeoff, via, land))


def test_px4_orbits_are_waypoints_on_the_circle_entered_from_the_approach_side():
    """PX4 multicopters fly no NAV_LOITER_TURNS: each orbit is waypoints on its circle,
    checked here with geodesic distances and bearings (geographiclib), not the builder's own
    spherical offsets."""
    options = MissionOptions(fly_around=True, orbit_radius_m=25.0, orbit_turns=1.5,
                             firmware='px4')
    mission = build_mission(HOME, ROUTE, [1, 3], options)
    assert MAV_CMD_NAV_LOITER_TURNS not in commands(mission)
    per_orbit = round(1.5 * ORBIT_WAYPOINTS_PER_TURN) + 1
    assert len(mission.items) == 1 + per_orbit + 1 + per_orbit + 1 + 1
    for start, centre, came_from in ((1, TARGET_A, HOME), (2 + per_orbit, TARGET_B, VIA)):
        orbit = mission.items[start:start + per_orbit]
        bearings = []
        for item in orbit:
            line = Geodesic.WGS84.Inverse(*centre, item.lat, item.lon)
            assert line['s12'] == pytest.approx(25.0, rel=0.005)
            bearings.append(line['azi1'])
        steps = [(b - a) % 360.0 for a, b in zip(bearings, bearings[1:])]
        assert steps == pytest.approx([360.0 / ORBIT_WAYPOINTS_PER_TURN] * (per_orbit - 1),
                                      abs=0.2)   # clockwise, one and a half turns
        towards = Geodesic.WGS84.Inverse(*centre, *came_from)['azi1']
        assert (bearings[0] - towards + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=0.2)
        assert all(item.command == MAV_CMD_NAV_WAYPOINT and item.alt == 100.0
                   for item in orbit)


def test_waypoints_per_target_and_rtl_without_land():
    options = MissionOptions(land=False, return_home=True, takeoff_altitude_m=30.0)
    mission = build_mission(HOME, ROUTE, [1, 3], options)
    assert commands(mission) == [MAV_CMD_NAV_TAKEOFF] + [MAV_CMD_NAV_WAYPOINT] * 4 + \
        [MAV_CMD_NAV_RETURN_TO_LAUNCH]
    assert mission.items[0].alt == 30.0
    assert mission.items[-1].frame == 2


def test_land_at_the_last_target_only_when_asked():
    options = MissionOptions(return_home=False, land=True, land_at_last_target=True)
    mission = build_mission(HOME, ROUTE[:4], [1, 3], options)
    assert commands(mission)[-1] == MAV_CMD_NAV_LAND
    assert (mission.items[-1].lat, mission.items[-1].lon) == TARGET_B


def test_returning_missions_fly_the_routes_return_leg_then_land_or_rtl():
    # the return leg's vertices are waypoints; RTL or LAND only once above home
    for land, last in ((True, MAV_CMD_NAV_LAND), (False, MAV_CMD_NAV_RETURN_TO_LAUNCH)):
        mission = build_mission(HOME, ROUTE, [1, 3], MissionOptions(land=land))
        back_home = mission.items[-2]
        assert (back_home.command, back_home.lat, back_home.lon) == (MAV_CMD_NAV_WAYPOINT, *HOME)
        assert (mission.items[-3].lat, mission.items[-3].lon) == TARGET_B
        assert commands(mission)[-1] == last


@pytest.mark.parametrize('route, targets, options, words', [
    # before: LAND at home (or RTL) straight from the last target, across whatever lies between
    (ROUTE[:4], [1, 3], MissionOptions(), 'its return leg is missing'),
    (ROUTE[:4], [1, 3], MissionOptions(land=False), 'its return leg is missing'),
    # before: "land" without "return" landed on the last target's centre
    (ROUTE[:4], [1, 3], MissionOptions(return_home=False),
     'land needs exactly one of return_home'),
    (ROUTE, [1, 3], MissionOptions(return_home=False, land_at_last_target=True),
     'does not end at its last target'),
    (ROUTE, [1, 3], MissionOptions(land_at_last_target=True),
     'land needs exactly one of return_home'),
    (ROUTE[:4], [1, 3], MissionOptions(return_home=False, land=False, land_at_last_target=True),
     'land_at_last_target without land'),
])
def test_endings_that_would_skip_planning_are_refused(route, targets, options, words):
    with pytest.raises(BridgeError) as error:
        build_mission(HOME, route, targets, options)
    assert error.value.code == BridgeCode.INVALID_INPUT
    assert words in error.value.message


def test_open_mission_ends_at_last_point():
    mission = build_mission(HOME, ROUTE[:4], [1, 3], MissionOptions(return_home=False,
                                                                    land=False))
    assert commands(mission) == [MAV_CMD_NAV_TAKEOFF] + [MAV_CMD_NAV_WAYPOINT] * 3


def test_amsl_altitudes_are_flown_as_given_and_land_at_the_home_altitude():
    options = MissionOptions(altitude_frame='amsl', home_alt_amsl_m=259.0, altitude_m=349.0)
    mission = build_mission(HOME, ROUTE, [1, 3], options)
    assert {item.frame for item in mission.items} == {0}
    assert mission.items[1].alt == 349.0 and mission.items[-1].alt == 259.0


def test_amsl_altitudes_without_a_home_altitude_are_refused():
    for options in (MissionOptions(altitude_frame='amsl', altitude_m=80.0),
                    MissionOptions(altitude_frame='amsl', altitude_m=80.0,
                                   home_alt_amsl_m=math.nan)):
        with pytest.raises(BridgeError) as error:
            build_mission(HOME, ROUTE, [1, 3], options)
        assert error.value.code == BridgeCode.INVALID_INPUT
        assert 'AMSL altitudes need the home altitude AMSL' in error.value.message
        assert 'home_alt_amsl_m' in error.value.message


def test_amsl_altitudes_below_home_are_refused():
    # "Fly over the houses at 80 m AMSL" with home at 259 m AMSL: 179 m underground
    options = MissionOptions(altitude_frame='amsl', altitude_m=80.0, home_alt_amsl_m=259.0)
    with pytest.raises(BridgeError) as error:
        build_mission(HOME, ROUTE, [1, 3], options)
    assert error.value.code == BridgeCode.LIMIT_VIOLATION
    assert '179.0 m below home' in error.value.message


def test_relative_missions_need_no_home_altitude():
    mission = build_mission(HOME, ROUTE, [1, 3], MissionOptions())
    assert math.isnan(mission.home_alt_amsl)
    assert mission.items[-1].alt == 0.0


def test_route_not_starting_at_home_keeps_its_first_point():
    mission = build_mission(HOME, ROUTE[1:], [0], MissionOptions())
    assert (mission.items[1].lat, mission.items[1].lon) == TARGET_A


@pytest.mark.parametrize('home, route, targets, options, code, words', [
    (HOME, [], [], MissionOptions(), BridgeCode.INVALID_INPUT, 'empty route'),
    (HOME, [HOME, (math.nan, HOME[1])], [], MissionOptions(), BridgeCode.INVALID_INPUT,
     'route point 1'),
    (HOME, [HOME, (HOME[0], math.inf)], [], MissionOptions(), BridgeCode.INVALID_INPUT,
     'finite'),
    (HOME, [HOME, (91.0, HOME[1])], [], MissionOptions(), BridgeCode.INVALID_INPUT,
     'out of range'),
    (HOME, [HOME, (HOME[0], -180.5)], [], MissionOptions(), BridgeCode.INVALID_INPUT,
     'out of range'),
    ((math.nan, 0.0), ROUTE, [], MissionOptions(), BridgeCode.INVALID_INPUT, 'home'),
    (HOME, ROUTE, [], MissionOptions(altitude_m=150.0), BridgeCode.LIMIT_VIOLATION,
     'exceeds the limit of 120.0 m'),
    (HOME, ROUTE, [], MissionOptions(takeoff_altitude_m=121.0), BridgeCode.LIMIT_VIOLATION,
     'takeoff_altitude_m'),
    (HOME, ROUTE, [], MissionOptions(altitude_m=-40.0), BridgeCode.LIMIT_VIOLATION,
     '40.0 m below home'),
    (HOME, ROUTE, [], MissionOptions(altitude_m=5.0), BridgeCode.LIMIT_VIOLATION,
     'under the minimum of 10.0 m'),
    (HOME, ROUTE, [], MissionOptions(takeoff_altitude_m=-1.0), BridgeCode.LIMIT_VIOLATION,
     'takeoff_altitude_m'),
    (HOME, ROUTE, [], MissionOptions(altitude_m=math.nan), BridgeCode.INVALID_INPUT,
     'finite'),
    (HOME, ROUTE, [], MissionOptions(min_altitude_m=0.0), BridgeCode.INVALID_INPUT,
     '0 < min_altitude_m'),
    (HOME, ROUTE, [], MissionOptions(min_altitude_m=130.0), BridgeCode.INVALID_INPUT,
     'min_altitude_m <= max_altitude_m'),
    (HOME, ROUTE, [], MissionOptions(max_items=5), BridgeCode.LIMIT_VIOLATION,
     'exceed the limit of 5'),
    (HOME, ROUTE, [7], MissionOptions(), BridgeCode.INVALID_INPUT, 'outside the route'),
    (HOME, ROUTE, [1, 1], MissionOptions(), BridgeCode.INVALID_INPUT, 'twice'),
    (HOME, ROUTE, [1], MissionOptions(fly_around=True, orbit_radius_m=0.0),
     BridgeCode.INVALID_INPUT, 'orbit_radius_m'),
    (HOME, ROUTE, [], MissionOptions(altitude_frame='agl'), BridgeCode.INVALID_INPUT,
     'altitude_frame'),
    (HOME, ROUTE, [], MissionOptions(firmware='inav'), BridgeCode.INVALID_INPUT, 'firmware'),
])
def test_bad_input_is_an_error_with_a_clear_message(home, route, targets, options, code, words):
    with pytest.raises(BridgeError) as error:
        build_mission(home, route, targets, options)
    assert error.value.code == code
    assert words in error.value.message


def test_the_altitude_limit_is_configurable_not_a_clamp():
    mission = build_mission(HOME, ROUTE, [], MissionOptions(altitude_m=150.0,
                                                            max_altitude_m=200.0))
    assert mission.items[1].alt == 150.0


def test_validate_mission_checks_amsl_heights_against_home():
    high = Mission(*HOME, 250.0, (MissionItem(16, 0, *HOME, 371.0),))
    with pytest.raises(BridgeError) as error:
        validate_mission(high)
    assert error.value.code == BridgeCode.LIMIT_VIOLATION and '121.0 m' in error.value.message
    validate_mission(Mission(*HOME, 250.0, (MissionItem(16, 0, *HOME, 369.0),)))


@pytest.mark.parametrize('home_alt, item, words', [
    (259.0, MissionItem(16, 0, *HOME, 80.0), '179.0 m below home'),
    (259.0, MissionItem(22, 0, *HOME, 265.0), 'under the minimum of 10.0 m'),
    (math.nan, MissionItem(16, 3, *HOME, -40.0), '40.0 m below home'),
    (math.nan, MissionItem(18, 3, *HOME, 0.0), 'under the minimum'),
    (math.nan, MissionItem(16, 10, *HOME, -5.0), 'below home'),
    (math.nan, MissionItem(16, 6, *HOME, 130.0), 'exceeds the limit'),
    (259.0, MissionItem(21, 0, *HOME, 0.0), '259.0 m below home'),
    (math.nan, MissionItem(21, 3, *HOME, -1.0), 'below home'),
])
def test_validate_mission_refuses_heights_outside_the_limits(home_alt, item, words):
    with pytest.raises(BridgeError) as error:
        validate_mission(Mission(*HOME, home_alt, (item,)))
    assert error.value.code == BridgeCode.LIMIT_VIOLATION
    assert words in error.value.message


def test_validate_mission_needs_a_home_altitude_for_amsl_items():
    with pytest.raises(BridgeError) as error:
        validate_mission(Mission(*HOME, math.nan, (MissionItem(16, 0, *HOME, 300.0),)))
    assert error.value.code == BridgeCode.INVALID_MISSION
    assert 'AMSL altitudes need the home altitude AMSL' in error.value.message


def test_validate_mission_allows_landing_at_home_and_items_without_a_height():
    validate_mission(Mission(*HOME, 259.0, (MissionItem(22, 3, *HOME, 30.0),
                                            MissionItem(21, 3, *HOME, 0.0),
                                            MissionItem(21, 0, *HOME, 259.0),
                                            MissionItem(20, 2, 0.0, 0.0, 0.0),
                                            MissionItem(201, 3, *HOME, 0.0))))


def test_geofence_from_bounds():
    fence = geofence_from_bounds(43.0, -85.5, 42.9, -85.4)
    assert fence.inclusion
    assert fence.polygon == ((43.0, -85.5), (43.0, -85.4), (42.9, -85.4), (42.9, -85.5))
    with pytest.raises(BridgeError) as error:
        geofence_from_bounds(42.9, -85.5, 43.0, -85.4)
    assert error.value.code == BridgeCode.INVALID_INPUT


def test_each_orbit_flies_its_own_radius_and_zero_flies_over():
    options = MissionOptions(fly_around=True, orbit_radius_m=25.0)
    mission = build_mission(HOME, ROUTE, [1, 3], options, orbit_radii_m=[12.5, 0.0])
    assert commands(mission) == [MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LOITER_TURNS,
                                 MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_WAYPOINT,
                                 MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND]
    assert mission.items[1].params[2] == 12.5
    assert (mission.items[3].lat, mission.items[3].lon) == TARGET_B   # flown over
    assert mission.target_items == (1, 3)
    px4 = build_mission(HOME, ROUTE, [1, 3], replace(options, firmware='px4'),
                        orbit_radii_m=[12.5, 0.0])
    circle = px4.items[1:2 + ORBIT_WAYPOINTS_PER_TURN]
    for item in circle:
        distance = Geodesic.WGS84.Inverse(*TARGET_A, item.lat, item.lon)['s12']
        assert distance == pytest.approx(12.5, abs=0.05)   # a spherical Earth there
    for radii in ([30.0, 10.0], [-1.0, 10.0], [math.nan, 10.0], [10.0]):
        with pytest.raises(BridgeError) as err:
            build_mission(HOME, ROUTE, [1, 3], options, orbit_radii_m=radii)
        assert err.value.code == BridgeCode.INVALID_INPUT
