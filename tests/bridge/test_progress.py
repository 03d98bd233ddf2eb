"""Progress by target and distance: the track's lengths against plane geometry of a route laid
out in metres, and which targets count as done for each item the vehicle flies."""

import math

import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.mission import MAV_CMD_NAV_LOITER_TURNS, Mission
from vlpa_bridge.progress import mission_track, target_progress
from vlpa_planning.geo import LocalFrame

from bridge_helpers import HOME

FRAME = LocalFrame(*HOME)
A = FRAME.to_latlon(300.0, 0.0)      # 300 m east of home
B = FRAME.to_latlon(300.0, 400.0)    # then 400 m north; 500 m back home
RADIUS = 20.0
ORBIT = 2.0 * math.pi * RADIUS
# planar lengths over 1 km differ from the geodesic by well under a metre
TOLERANCE_M = 0.5


def mission(firmware='ardupilot', fly_around=True, **options):
    built = build_mission(HOME, [HOME, A, B, HOME], [1, 2], MissionOptions(
        fly_around=fly_around, orbit_radius_m=RADIUS, firmware=firmware, **options))
    # the route's targets in visiting order are its targets 1 and 0
    return Mission(built.home_lat, built.home_lon, built.home_alt_amsl, built.items,
                   target_items=built.target_items, target_ids=(1, 0))


def test_the_track_is_the_flown_lines_plus_every_orbit():
    track = mission_track(mission())
    assert track.total_m == pytest.approx(300 + 400 + 500 + 2 * ORBIT, abs=TOLERANCE_M)
    assert track.end_m[-1] == track.total_m
    assert all(b >= a for a, b in zip(track.end_m, track.end_m[1:]))
    straight = mission_track(mission(fly_around=False))
    assert straight.total_m == pytest.approx(1200.0, abs=TOLERANCE_M)


def test_an_rtl_ending_flies_back_to_home():
    track = mission_track(mission(land=False))
    assert track.total_m == pytest.approx(1200 + 2 * ORBIT, abs=TOLERANCE_M)


def test_px4_orbits_as_waypoints_count_about_the_same_circle():
    """PX4 flies each orbit as waypoints on the circle: the track follows them, a polygon a
    little shorter than the circle, entered from and left to the circle's edge."""
    track = mission_track(mission(firmware='px4'))
    circle_polygon = 2 * 12 * RADIUS * math.sin(math.pi / 12)
    assert track.total_m == pytest.approx(1200 + 2 * circle_polygon, abs=2 * 2 * RADIUS)
    assert track.total_m < 1200 + 2 * ORBIT + 4 * RADIUS


def test_targets_are_done_once_the_vehicle_moves_past_them():
    m = mission()
    track = mission_track(m)
    orbit_a, orbit_b = m.target_items
    assert [m.items[i].command for i in (orbit_a, orbit_b)] == [MAV_CMD_NAV_LOITER_TURNS] * 2

    start = target_progress(m, track, None, None)
    assert (start.done, start.next, start.flown_m) == ((), 0, 0.0)
    assert start.remaining_m == track.total_m

    arrived = target_progress(m, track, orbit_a, orbit_a)
    assert arrived.done == ()   # an orbit is reached on arrival, before it is flown
    halfway = FRAME.to_latlon(300.0, 200.0)
    flying_to_b = target_progress(m, track, orbit_b, orbit_a, halfway)
    assert (flying_to_b.done, flying_to_b.next) == ((0,), 1)
    assert flying_to_b.flown_m == pytest.approx(300 + ORBIT + 200, abs=TOLERANCE_M)
    assert flying_to_b.flown_m + flying_to_b.remaining_m == pytest.approx(track.total_m)

    landing = target_progress(m, track, len(m.items) - 1, orbit_b)
    assert (landing.done, landing.next) == ((0, 1), None)


def test_a_position_off_the_leg_never_counts_more_than_the_leg():
    m = mission()
    track = mission_track(m)
    orbit_b = m.target_items[1]
    beyond = FRAME.to_latlon(300.0, 900.0)
    progress = target_progress(m, track, orbit_b, None, beyond)
    assert progress.flown_m == pytest.approx(track.end_m[orbit_b - 1])
    at_b = target_progress(m, track, orbit_b, None, B)
    assert at_b.flown_m == pytest.approx(track.end_m[orbit_b] - ORBIT, abs=TOLERANCE_M)


def test_a_fly_over_target_is_done_when_reached():
    m = mission(fly_around=False)
    track = mission_track(m)
    first = m.target_items[0]
    assert target_progress(m, track, first, first).done == (0,)
    assert target_progress(m, track, first, first - 1).done == ()


def test_px4_target_is_done_at_the_last_waypoint_of_its_circle():
    m = mission(firmware='px4')
    track = mission_track(m)
    last_of_a = m.target_items[0]
    assert target_progress(m, track, last_of_a, last_of_a).done == (0,)
    assert target_progress(m, track, last_of_a, last_of_a - 1).done == ()


def test_a_mission_without_targets_still_has_distances():
    m = mission()
    bare = Mission(m.home_lat, m.home_lon, m.home_alt_amsl, m.items)
    progress = target_progress(bare, mission_track(bare), 2, 1)
    assert (progress.done, progress.next) == ((), None)
    assert progress.flown_m == pytest.approx(300 + ORBIT, abs=TOLERANCE_M)
