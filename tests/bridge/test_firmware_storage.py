"""Readback against vehicles that store items the way their firmware is documented to
(signing_vehicle.py: ArduPilot drops params, rounds altitudes to centimetres and puts its own
home at seq 0; PX4 keeps what it got; fences and rally points stored apart from the mission),
and a link that refuses to talk to the other autopilot than it is set up for."""

from dataclasses import replace

import pytest
from geographiclib.geodesic import Geodesic

from vlpa_bridge.builder import (MissionOptions, build_mission, check_inside_fence,
                                 geofence_from_bounds)
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.fence import rally_at_home
from vlpa_bridge.link import LinkConfig, MavlinkLink
from vlpa_bridge.mission import (MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_WAYPOINT, FenceCircle,
                                 Geofence)
from vlpa_bridge.qgc_files import write_plan
from vlpa_bridge.upload_cli import upload_main

from bridge_helpers import HOME, free_udp_port
from signing_vehicle import VEHICLE_HOME, SigningVehicle

MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY = 0, 1, 2
FAST = dict(link_timeout_s=1.5, item_timeout_s=0.4, retries=3, command_timeout_s=0.4)
VISIT = [HOME, (HOME[0] - 0.001, HOME[1] + 0.001), (HOME[0] - 0.002, HOME[1] + 0.0005), HOME]


@pytest.fixture
def vehicle(request):
    vehicle = SigningVehicle(free_udp_port(), firmware=request.param)
    yield vehicle
    vehicle.stop()


def upload(vehicle, convention: str, mission):
    with MavlinkLink(LinkConfig(vehicle.url, convention=convention, **FAST)) as link:
        assert link.wait_connected(5.0), 'no heartbeat from the vehicle'
        return link.upload(mission)


@pytest.mark.parametrize('vehicle', ['ardupilot'], indirect=True)
def test_what_ardupilot_keeps_reads_back_as_verified(vehicle):
    # an altitude between centimetres, NaN yaw and a fly-around: all kept differently
    mission = build_mission(HOME, VISIT, [1, 2], MissionOptions(
        altitude_m=60.004, home_alt_amsl_m=259.26, fly_around=True, orbit_turns=2.0,
        orbit_radius_m=25.0))
    result = upload(vehicle, 'ardupilot', mission)
    assert result.code == BridgeCode.SUCCESS, result.message
    held = vehicle.mission
    assert held[0] == VEHICLE_HOME != (HOME[0], HOME[1])
    assert {item.z for item in held[2:4]} == {60.0}
    assert [item.command for item in held[2:4]] == [MAV_CMD_NAV_LOITER_TURNS] * 2
    assert all(item.param4 == 0.0 for item in held)


@pytest.mark.parametrize('vehicle', ['ardupilot'], indirect=True)
def test_a_real_difference_still_fails_the_readback(vehicle):
    # 3 cm differ by more than ArduPilot's resolution: an item the vehicle did not keep as sent
    mission = build_mission(HOME, VISIT, [1, 2], MissionOptions(altitude_m=60.0))
    vehicle_keeps = vehicle._finish_upload

    def lower_one():
        vehicle_keeps()
        vehicle.mission = (*vehicle.mission[:2], vehicle.mission[2]._replace(z=59.97),
                           *vehicle.mission[3:])
    vehicle._finish_upload = lower_one
    result = upload(vehicle, 'ardupilot', mission)
    assert result.code == BridgeCode.READBACK_MISMATCH, result.message
    assert 'item 2: z' in result.message


@pytest.mark.parametrize('vehicle', ['ardupilot', 'px4'], indirect=True)
def test_a_link_set_up_for_the_other_autopilot_sends_nothing(vehicle):
    other = {'ardupilot': 'px4', 'px4': 'ardupilot'}[vehicle.firmware]
    mission = build_mission(HOME, VISIT, [1, 2], MissionOptions())
    result = upload(vehicle, other, mission)
    assert result.code == BridgeCode.INVALID_INPUT
    assert f'HEARTBEAT says {vehicle.firmware}' in result.message, result.message
    assert 'MISSION_COUNT' not in vehicle.accepted and vehicle.mission == ()


@pytest.mark.parametrize('vehicle', ['px4'], indirect=True)
def test_a_px4_orbit_reaches_the_vehicle_as_waypoints(vehicle):
    mission = build_mission(HOME, VISIT, [1, 2], MissionOptions(
        firmware='px4', fly_around=True, orbit_turns=1.0, orbit_radius_m=25.0))
    result = upload(vehicle, 'px4', mission)
    assert result.code == BridgeCode.SUCCESS, result.message
    commands = [item.command for item in vehicle.mission]
    assert MAV_CMD_NAV_LOITER_TURNS not in commands
    assert commands.count(MAV_CMD_NAV_WAYPOINT) == 2 * 13 + 1   # two orbits, then home


@pytest.mark.parametrize('vehicle', ['ardupilot', 'px4'], indirect=True)
def test_the_geofence_goes_first_and_is_read_back(vehicle):
    """MAVSDK takes fences too but this vehicle shows what it holds per mission type."""
    mission = build_mission(HOME, VISIT, [1, 2], MissionOptions())
    fence = geofence_from_bounds(HOME[0] + 0.005, HOME[1] - 0.005, HOME[0] - 0.005,
                                 HOME[1] + 0.005, margin_m=30.0)
    result = upload(vehicle, vehicle.firmware, replace(mission, fence=(fence,)))
    assert result.code == BridgeCode.SUCCESS, result.message
    assert 'geofence verified (4 items)' in result.message
    held = [(item.command, item.param1, item.x / 1e7, item.y / 1e7) for item in vehicle.fence]
    assert held == [(5001, 4.0, pytest.approx(lat, abs=1e-7), pytest.approx(lon, abs=1e-7))
                    for lat, lon in fence.polygon]
    # 30 m outside the bounds, by geodesic distance
    north = Geodesic.WGS84.Inverse(HOME[0] + 0.005, HOME[1], fence.polygon[0][0], HOME[1])
    assert north['s12'] == pytest.approx(30.0, abs=0.2)
    assert vehicle.uploads == [MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_MISSION]
    assert len(vehicle.mission) == len(mission.items) + (vehicle.firmware == 'ardupilot')


@pytest.mark.parametrize('vehicle', ['px4'], indirect=True)
def test_a_mission_outside_its_fence_is_refused_before_any_upload(vehicle):
    mission = build_mission(HOME, VISIT, [1, 2], MissionOptions(fly_around=True,
                                                                orbit_radius_m=120.0))
    # the targets are ~111 m inside the south and east bounds: a 120 m orbit reaches out
    fence = geofence_from_bounds(HOME[0] + 0.001, HOME[1] - 0.001, HOME[0] - 0.003,
                                 HOME[1] + 0.0024)
    with pytest.raises(BridgeError) as refused:
        check_inside_fence(mission, fence)
    assert refused.value.code == BridgeCode.LIMIT_VIOLATION
    assert 'radius 120 m' in refused.value.message and 'outside the geofence' in \
        refused.value.message
    check_inside_fence(mission, geofence_from_bounds(
        HOME[0] + 0.001, HOME[1] - 0.001, HOME[0] - 0.003, HOME[1] + 0.0024, margin_m=60.0))


EXCLUSION = Geofence(((HOME[0] - 0.0012, HOME[1] + 0.0030), (HOME[0] - 0.0012, HOME[1] + 0.0040),
                      (HOME[0] - 0.0020, HOME[1] + 0.0035)), inclusion=False)
TOWER = FenceCircle(HOME[0] - 0.0030, HOME[1] - 0.0010, 41.0)


def fenced(mission):
    fence = geofence_from_bounds(HOME[0] + 0.005, HOME[1] - 0.005, HOME[0] - 0.005,
                                 HOME[1] + 0.005, margin_m=30.0)
    return replace(mission, fence=(fence, EXCLUSION, TOWER),
                   rally=(rally_at_home(mission, 60.0),))


@pytest.mark.parametrize('vehicle', ['ardupilot', 'px4'], indirect=True)
def test_exclusions_and_rally_points_are_uploaded_and_read_back(vehicle):
    """MAVSDK's MissionRawServer takes fence and rally uploads as the mission: this pymavlink
    vehicle stores each mission type apart and shows what it holds."""
    mission = fenced(build_mission(HOME, VISIT, [1, 2], MissionOptions(altitude_m=60.0)))
    result = upload(vehicle, vehicle.firmware, mission)
    assert result.code == BridgeCode.SUCCESS, result.message
    assert 'geofence verified (8 items)' in result.message
    assert 'rally points verified (1 items)' in result.message
    assert vehicle.uploads == [MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY,
                               MAV_MISSION_TYPE_MISSION]
    held = [(item.command, item.param1, item.x, item.y) for item in vehicle.fence]
    assert held[:4] == [(5001, 4.0, round(lat * 1e7), round(lon * 1e7))
                        for lat, lon in mission.fence[0].polygon]
    assert held[4:7] == [(5002, 3.0, round(lat * 1e7), round(lon * 1e7))
                         for lat, lon in EXCLUSION.polygon]
    assert held[7] == (5004, 41.0, round(TOWER.lat * 1e7), round(TOWER.lon * 1e7))
    (rally,) = vehicle.rally
    assert (rally.command, rally.frame, rally.x, rally.y, rally.z) == \
        (5100, 3, round(HOME[0] * 1e7), round(HOME[1] * 1e7), 60.0)
    assert len(vehicle.mission) == len(mission.items) + (vehicle.firmware == 'ardupilot')


@pytest.mark.parametrize('vehicle', ['px4'], indirect=True)
def test_a_rally_point_read_back_otherwise_fails_before_the_mission(vehicle):
    vehicle_keeps = vehicle._finish_upload

    def lower_the_rally_point():
        vehicle_keeps()
        if vehicle.rally:
            vehicle.held[MAV_MISSION_TYPE_RALLY] = (vehicle.rally[0]._replace(z=50.0),)
    vehicle._finish_upload = lower_the_rally_point
    result = upload(vehicle, 'px4', fenced(build_mission(HOME, VISIT, [1, 2], MissionOptions(
        firmware='px4'))))
    assert result.code == BridgeCode.READBACK_MISMATCH, result.message
    assert result.message.startswith('rally points: ') and 'altitude sent 60' in result.message
    assert 'the mission was not sent' in result.message
    assert MAV_MISSION_TYPE_MISSION not in vehicle.uploads and vehicle.mission == ()


def test_a_vehicle_without_rally_points_still_takes_the_mission():
    vehicle = SigningVehicle(free_udp_port(), firmware='px4',
                             unsupported=(MAV_MISSION_TYPE_RALLY,))
    try:
        mission = fenced(build_mission(HOME, VISIT, [1, 2], MissionOptions(firmware='px4')))
        result = upload(vehicle, 'px4', mission)
    finally:
        vehicle.stop()
    assert result.code == BridgeCode.SUCCESS, result.message
    assert 'the vehicle takes no rally points (MAV_MISSION_UNSUPPORTED)' in result.message
    assert 'geofence verified (8 items)' in result.message
    assert vehicle.uploads == [MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY,
                               MAV_MISSION_TYPE_MISSION]
    assert vehicle.rally == () and len(vehicle.mission) == len(mission.items)


@pytest.mark.parametrize('vehicle', ['ardupilot'], indirect=True)
def test_vlpa_upload_sends_a_plans_fence_and_rally_unless_told_not_to(vehicle, tmp_path):
    mission = fenced(build_mission(HOME, VISIT, [1, 2], MissionOptions(altitude_m=60.0)))
    path = tmp_path / 'mission.plan'
    write_plan(path, mission)
    assert upload_main([str(path), '--connection', vehicle.url, '--timeout', '5']) == 0
    assert vehicle.uploads == [MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY,
                               MAV_MISSION_TYPE_MISSION]
    assert len(vehicle.fence) == 8 and len(vehicle.rally) == 1
    vehicle.uploads.clear()
    assert upload_main([str(path), '--connection', vehicle.url, '--timeout', '5',
                        '--no-fence', '--no-rally']) == 0
    assert vehicle.uploads == [MAV_MISSION_TYPE_MISSION]
