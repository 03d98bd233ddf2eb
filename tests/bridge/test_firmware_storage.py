"""Readback against vehicles that store items the way their firmware is documented to
(signing_vehicle.py: ArduPilot drops params, rounds altitudes to centimetres and puts its own
home at seq 0; PX4 keeps what it got), and a link that refuses to talk to the other autopilot
than it is set up for."""

import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.errors import BridgeCode
from vlpa_bridge.link import LinkConfig, MavlinkLink
from vlpa_bridge.mission import MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_WAYPOINT

from bridge_helpers import HOME, free_udp_port
from signing_vehicle import VEHICLE_HOME, SigningVehicle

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
