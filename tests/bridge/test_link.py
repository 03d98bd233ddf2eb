"""The link against a real vehicle-side mission implementation (MAVSDK, own process)."""

import math
import os
import select
import socket
import threading
import time

import pytest
from pymavlink import mavutil

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.link import LinkConfig, LinkState, MavlinkLink, ardupilot_auto_mode
from vlpa_bridge.wire import to_wire
from vlpa_bridge.mission import MAV_CMD_NAV_LOITER_TURNS, Mission, MissionItem

from bridge_helpers import HOME, Vehicle, free_udp_port

FAST = dict(link_timeout_s=1.5, item_timeout_s=0.4, retries=3, command_timeout_s=0.4)


def make_link(vehicle, convention='ardupilot', **kwargs):
    events = {'state': [], 'progress': [], 'position': []}
    link = MavlinkLink(LinkConfig(vehicle.url, convention=convention, **{**FAST, **kwargs}),
                       on_link_state=events['state'].append,
                       on_progress=events['progress'].append,
                       on_position=events['position'].append)
    assert link.wait_connected(5.0), 'no heartbeat from the MAVSDK vehicle'
    return link, events


def planned_mission(route, **options):
    targets = list(range(5, len(route) - 1, 10))
    opts = MissionOptions(home_alt_amsl_m=259.26, fly_around=True, orbit_radius_m=25.0,
                          **options)
    return build_mission(HOME, route, targets, opts)


def same_float32(ours, theirs):
    if math.isnan(ours):
        return math.isnan(theirs)
    return math.isclose(ours, theirs, rel_tol=1e-6, abs_tol=1e-6)


@pytest.mark.parametrize('convention', ['ardupilot', 'px4'])
def test_upload_of_a_planned_route_arrives_field_by_field(vehicle, route, convention):
    mission = planned_mission(route)
    assert len(mission.items) >= 100
    assert any(item.command == MAV_CMD_NAV_LOITER_TURNS for item in mission.items)
    link, _ = make_link(vehicle, convention)
    with link:
        result = link.upload(mission)
    assert result.code == BridgeCode.SUCCESS, result.message
    assert result.ack_type == 0 and result.ack_name == 'MAV_MISSION_ACCEPTED'

    received = vehicle.wait_for('mission')
    assert received['result'] == 'SUCCESS'
    sent = to_wire(mission, convention)
    assert len(received['items']) == len(sent) == len(mission.items) + (convention == 'ardupilot')
    for ours, theirs in zip(sent, received['items']):
        for name in ('seq', 'frame', 'command', 'autocontinue', 'x', 'y'):
            assert getattr(ours, name) == theirs[name], (ours.seq, name)
        for name in ('param1', 'param2', 'param3', 'param4', 'z'):
            assert same_float32(getattr(ours, name), theirs[name]), (ours.seq, name)
        assert theirs['mission_type'] == 0
    first = received['items'][1 if convention == 'ardupilot' else 0]
    assert first['x'] == round(mission.items[0].lat * 1e7)


def test_upload_never_starts_the_mission(vehicle, route):
    link, _ = make_link(vehicle)
    with link:
        assert link.upload(planned_mission(route)).ok
        time.sleep(0.3)
    assert not [e for e in vehicle.events if e['event'] in ('arm', 'mode')]


@pytest.mark.parametrize('kill_at', [0, 40, -1])
def test_vehicle_killed_mid_upload_is_an_error_within_the_timeout(vehicle, route, kill_at):
    mission = planned_mission(route)
    last_seq = len(mission.items)  # ArduPilot convention: home at 0, items 1..n
    kill_at = last_seq if kill_at < 0 else kill_at
    link, events = make_link(vehicle)
    killed = []

    def kill_at_item(seq, count):
        if seq == kill_at and not killed:
            vehicle.kill()
            killed.append(seq)

    with link:
        started = time.monotonic()
        result = link.upload(mission, on_item_sent=kill_at_item)
        elapsed = time.monotonic() - started
    assert killed == [kill_at], 'the vehicle was not killed mid-upload'
    assert result.code in (BridgeCode.LINK_LOST, BridgeCode.TIMEOUT), result
    assert not result.ok
    assert result.items_sent >= kill_at + 1
    # at most the upload and the readback each wait out the heartbeat timeout
    bound = 2 * FAST['link_timeout_s'] + FAST['item_timeout_s'] * (FAST['retries'] + 1) + 1.0
    assert elapsed < bound
    assert LinkState.LOST in events['state'] or result.code == BridgeCode.TIMEOUT


def test_a_transfer_past_its_time_limit_is_cancelled(vehicle, route):
    """A slow link (each item held back 50 ms) against a 0.5 s limit: TIMEOUT soon after the
    limit, with the cancel sent. MAVSDK ignores the cancel, ends its side on its own timeout
    and keeps the items it took: the answer warns of that, and a new upload then replaces
    them."""
    mission = planned_mission(route)
    link, _ = make_link(vehicle)
    with link:
        started = time.monotonic()
        slow = link.upload(mission, timeout_s=0.5, on_item_sent=lambda seq, n: time.sleep(0.05))
        elapsed = time.monotonic() - started
        assert slow.code == BridgeCode.TIMEOUT and 'cancelled' in slow.message, slow
        assert 'read the mission back or clear it' in slow.message
        assert 0 < slow.items_sent < len(mission.items)
        assert 0.5 <= elapsed < 0.5 + FAST['item_timeout_s'] + 0.5
        vehicle.wait_for('mission', timeout=20, where=lambda e: e['result'] == 'TIMEOUT')
        assert len(link.download().items) <= slow.items_sent
        again = link.upload(mission)
    assert again.code == BridgeCode.SUCCESS, again.message
    received = vehicle.wait_for('mission', where=lambda e: e['result'] == 'SUCCESS')
    assert len(received['items']) == len(mission.items) + 1


def test_link_lost_is_reported_after_the_heartbeat_timeout(vehicle):
    link, events = make_link(vehicle)
    with link:
        assert link.state == LinkState.CONNECTED
        vehicle.kill()
        lost_by = time.monotonic() + FAST['link_timeout_s'] + 1.0
        while link.state != LinkState.LOST and time.monotonic() < lost_by:
            time.sleep(0.05)
        assert link.state == LinkState.LOST
        assert events['state'] == [LinkState.CONNECTED, LinkState.LOST]
        result = link.upload(planned_mission([HOME, (HOME[0] + 0.001, HOME[1]), HOME]))
    assert result.code == BridgeCode.LINK_LOST


@pytest.mark.parametrize('convention', ['ardupilot', 'px4'])
def test_progress_reports_every_reached_item_in_order(vehicle, convention):
    route = [HOME] + [(HOME[0] + 0.0002 * i, HOME[1] + 0.0001 * i) for i in range(1, 8)]
    mission = planned_mission(route, return_home=False, land=False)
    link, events = make_link(vehicle, convention)
    offset = 1 if convention == 'ardupilot' else 0
    with link:
        assert link.upload(mission).ok
        assert link.set_current(offset).ok
        for _ in mission.items:
            vehicle.command('complete')
            vehicle.wait_for('completed')
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and \
                len([p for p in events['progress'] if p.kind == 'reached']) < len(mission.items):
            time.sleep(0.05)
    reached = [p for p in events['progress'] if p.kind == 'reached']
    assert [p.seq for p in reached] == [i + offset for i in range(len(mission.items))]
    assert [p.item_index for p in reached] == list(range(len(mission.items)))
    assert all(p.total == len(mission.items) for p in reached)
    currents = [p.seq for p in events['progress'] if p.kind == 'current' and p.total]
    assert currents == sorted(currents)
    assert set(range(offset, offset + len(mission.items))) <= set(currents)


def test_position_telemetry_arrives(vehicle):
    link, events = make_link(vehicle)
    with link:
        deadline = time.monotonic() + 3.0
        while not (events['position'] and events['position'][-1].gps) and \
                time.monotonic() < deadline:
            time.sleep(0.05)
    position = events['position'][-1]
    assert position.lat == pytest.approx(42.88, abs=1e-7)
    assert position.lon == pytest.approx(-85.41, abs=1e-7)
    assert position.alt_amsl_m == pytest.approx(300.0, abs=0.01)
    assert position.relative_alt_m == pytest.approx(100.0, abs=0.01)
    assert position.heading_deg == pytest.approx(90.0, abs=0.01)
    # GPS_RAW_INT: fix type, satellites, the ellipsoid height and accuracies
    gps = position.gps
    assert (gps.fix_type, gps.satellites) == (3, 11)
    assert gps.alt_ellipsoid_m == pytest.approx(266.0, abs=0.01)
    accuracies = (gps.horizontal_accuracy_m, gps.vertical_accuracy_m)
    assert accuracies == pytest.approx((0.8, 1.5), abs=0.01)


def test_clear_and_download(vehicle, route):
    link, _ = make_link(vehicle, 'px4')
    with link:
        assert link.upload(planned_mission(route)).ok
        before = link.download()
        assert before.ok, before.message
        assert len(before.items) > 100
        cleared = link.clear()
        assert cleared.code == BridgeCode.SUCCESS, cleared.message
        vehicle.wait_for('clear')
        after = link.download()
    assert after.code == BridgeCode.SUCCESS and after.items == ()


def test_start_is_explicit_and_reports_each_step(vehicle, route):
    link, _ = make_link(vehicle, 'px4')
    with link:
        assert link.upload(planned_mission(route)).ok
        armed_and_mode = link.start(mission_start=False)
        assert armed_and_mode.code == BridgeCode.SUCCESS, armed_and_mode.message
        assert vehicle.wait_for('arm')['armed'] is True
        assert vehicle.wait_for('mode')['mode'] == 'MISSION'
        # MAVSDK's server answers no MAV_CMD_MISSION_START: the step must not pass as done.
        unanswered = link.start(arm=False, set_mode=False)
    assert unanswered.code == BridgeCode.TIMEOUT
    assert 'mission start' in unanswered.message


@pytest.mark.parametrize('mav_type, auto', [
    (mavutil.mavlink.MAV_TYPE_QUADROTOR, 3), (mavutil.mavlink.MAV_TYPE_HEXAROTOR, 3),
    (mavutil.mavlink.MAV_TYPE_FIXED_WING, 10), (mavutil.mavlink.MAV_TYPE_VTOL_QUADROTOR, 10),
    (mavutil.mavlink.MAV_TYPE_GROUND_ROVER, 10), (mavutil.mavlink.MAV_TYPE_SURFACE_BOAT, 10),
    (mavutil.mavlink.MAV_TYPE_SUBMARINE, 3)])
def test_ardupilot_auto_is_the_vehicle_types_own_mode_number(mav_type, auto):
    # ArduPilot's docs: Copter AUTO 3, Plane AUTO 10 (3 is TRAINING), Rover AUTO 10 (3 is
    # STEERING), Sub AUTO 3.
    assert ardupilot_auto_mode(mav_type) == auto


def test_a_vehicle_type_without_an_ardupilot_auto_mode_is_refused():
    with pytest.raises(BridgeError) as caught:
        ardupilot_auto_mode(mavutil.mavlink.MAV_TYPE_GENERIC)
    assert caught.value.code == BridgeCode.INVALID_INPUT and 'GENERIC' in caught.value.message
    with pytest.raises(BridgeError) as caught:
        ardupilot_auto_mode(None)
    assert caught.value.code == BridgeCode.NOT_READY


def test_no_ardupilot_mode_is_sent_to_a_vehicle_of_unknown_type(vehicle):
    # MAVSDK's autopilot says MAV_TYPE_GENERIC: no AUTO number is known for it, so none is sent
    link, _ = make_link(vehicle, 'ardupilot')
    with link:
        result = link.start(mission_start=False)
    assert result.code == BridgeCode.INVALID_INPUT
    assert 'MAV_TYPE_GENERIC' in result.message
    assert not [e for e in vehicle.events if e['event'] in ('arm', 'mode')], 'armed anyway'


def test_invalid_missions_are_refused_before_any_traffic(vehicle):
    link, _ = make_link(vehicle)
    nan_item = MissionItem(16, 3, math.nan, HOME[1], 50.0)
    high_item = MissionItem(16, 3, HOME[0], HOME[1], 500.0)
    with link:
        nan_result = link.upload(Mission(*HOME, 259.0, (nan_item,)))
        high_result = link.upload(Mission(*HOME, 259.0, (high_item,)))
        empty_result = link.upload(Mission(*HOME, 259.0, ()))
    assert nan_result.code == BridgeCode.INVALID_MISSION and 'finite' in nan_result.message
    assert high_result.code == BridgeCode.LIMIT_VIOLATION
    assert empty_result.code == BridgeCode.INVALID_MISSION
    time.sleep(0.2)
    assert not [e for e in vehicle.events if e['event'] == 'mission']


def test_no_vehicle_means_not_ready():
    link = MavlinkLink(LinkConfig(f'udpout:127.0.0.1:{free_udp_port()}', **FAST))
    with link:
        assert not link.wait_connected(0.5)
        result = link.upload(planned_mission([HOME, (HOME[0] + 0.001, HOME[1]), HOME]))
    assert result.code == BridgeCode.NOT_READY


@pytest.mark.parametrize('url', ['', 'udp', 'http://x:1', 'udpin:127.0.0.1', 'tcp:host:0',
                                 'udpout:127.0.0.1:99999'])
def test_bad_connection_urls_raise(url):
    with pytest.raises(BridgeError) as error:
        MavlinkLink(LinkConfig(url))
    assert error.value.code == BridgeCode.INVALID_INPUT


def test_operations_from_two_threads_are_serialised(vehicle, route):
    mission = planned_mission(route)
    link, _ = make_link(vehicle)
    results = []
    with link:
        threads = [threading.Thread(target=lambda: results.append(link.upload(mission)))
                   for _ in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(20)
    assert [r.code for r in results] == [BridgeCode.SUCCESS] * 2


def test_upload_over_a_serial_port(vehicle, route):
    """serial: URL through a pseudo-terminal, relayed byte for byte to the vehicle's UDP port."""
    master, slave = os.openpty()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(('127.0.0.1', 0))
    stop = threading.Event()

    def relay():
        while not stop.is_set():
            ready, _, _ = select.select([master, udp], [], [], 0.05)
            if master in ready:
                udp.sendto(os.read(master, 4096), ('127.0.0.1', vehicle.port))
            if udp in ready:
                os.write(master, udp.recv(65536))

    thread = threading.Thread(target=relay, daemon=True)
    thread.start()
    try:
        link = MavlinkLink(LinkConfig(f'serial:{os.ttyname(slave)}:115200', **FAST))
        with link:
            assert link.wait_connected(5.0)
            result = link.upload(planned_mission(route))
    finally:
        stop.set()
        thread.join(2)
        udp.close()
        os.close(master)
        os.close(slave)
    assert result.code == BridgeCode.SUCCESS, result.message
    assert len(vehicle.wait_for('mission')['items']) == len(planned_mission(route).items) + 1


def test_tcp_upload_then_vehicle_death_is_link_lost(tcp_vehicle, route):
    link, events = make_link(tcp_vehicle)
    with link:
        assert link.upload(planned_mission(route)).ok
        tcp_vehicle.kill()
        deadline = time.monotonic() + FAST['link_timeout_s'] + 1.0
        while link.state != LinkState.LOST and time.monotonic() < deadline:
            time.sleep(0.05)
        assert link.state == LinkState.LOST
        assert link.clear().code == BridgeCode.LINK_LOST
    assert events['state'] == [LinkState.CONNECTED, LinkState.LOST]


def test_link_recovers_when_the_vehicle_comes_back(vehicle, route):
    link, events = make_link(vehicle)
    with link:
        vehicle.kill()
        deadline = time.monotonic() + FAST['link_timeout_s'] + 1.0
        while link.state != LinkState.LOST and time.monotonic() < deadline:
            time.sleep(0.05)
        reborn = Vehicle(vehicle.port)
        try:
            assert link.wait_connected(5.0)
            result = link.upload(planned_mission(route))
            received = reborn.wait_for('mission')['items']
        finally:
            reborn.stop()
    assert result.code == BridgeCode.SUCCESS, result.message
    assert len(received) == len(planned_mission(route).items) + 1
    assert events['state'] == [LinkState.CONNECTED, LinkState.LOST, LinkState.CONNECTED]


def test_home_position_is_asked_for_on_connection_and_reported_with_its_altitude():
    """A pymavlink autopilot that answers MAV_CMD_REQUEST_MESSAGE(HOME_POSITION) (MAVSDK's
    server sends no home altitude, so it cannot show the conversion)."""
    port = free_udp_port()
    autopilot = mavutil.mavlink_connection(f'udpin:127.0.0.1:{port}', source_system=1,
                                           source_component=1)
    homes, stop = [], threading.Event()

    def fly():
        while not stop.is_set():
            autopilot.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                         mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
            msg = autopilot.recv_match(type='COMMAND_LONG', blocking=True, timeout=0.2)
            if msg is not None and msg.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE \
                    and int(msg.param1) == mavutil.mavlink.MAVLINK_MSG_ID_HOME_POSITION:
                autopilot.mav.home_position_send(428812345, -854123456, 259123, 0, 0, 0,
                                                 [1, 0, 0, 0], 0, 0, 0)
    thread = threading.Thread(target=fly)
    thread.start()
    link = MavlinkLink(LinkConfig(f'udpout:127.0.0.1:{port}', **FAST),
                       on_home=lambda *home: homes.append(home))
    try:
        with link:
            deadline = time.monotonic() + 5
            while not homes and time.monotonic() < deadline:
                time.sleep(0.05)
    finally:
        stop.set()
        thread.join()
        autopilot.close()
    assert homes and homes[0] == pytest.approx((42.8812345, -85.4123456, 259.123))
