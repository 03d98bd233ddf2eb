"""The bridge node in its own process over real DDS, against the MAVSDK vehicle in another.

A refined route built as the A* node builds it (latched) -> mission files and a latched status;
uploads only through `mission/upload` (auto_upload off), verified against what the vehicle
received; progress, position, link loss, clear and start with explicit codes. A second node with
the ArduPilot convention checks auto_upload and the home-at-seq-0 numbering of the progress.
"""
import json
import math
import os
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import replace
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import NavSatFix
from vlpa_interfaces.msg import (ErrorCode, HomePosition, MissionOptions,  # noqa: E402
                                 MissionProgress, MissionStatus, Route, VehicleState)
from vlpa_interfaces.srv import ClearMission, StartMission, UploadMission

os.environ['MAVLINK20'] = '1'
from pymavlink import mavutil, mavwp  # noqa: E402
from geographiclib.geodesic import Geodesic  # noqa: E402

from vlpa_bridge.builder import ORBIT_WAYPOINTS_PER_TURN  # noqa: E402
from vlpa_bridge.mission import (MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_RETURN_TO_LAUNCH,  # noqa
                                 MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT)
from vlpa_bridge.qgc_files import read_plan, read_waypoints, write_waypoints  # noqa: E402
from vlpa_bridge.wire import to_wire  # noqa: E402
from vlpa_perception.synthetic import make_tile  # noqa: E402
from vlpa_planning.conversions import (error, fill_route_geometry, georef_to_msg,  # noqa: E402
                                       pointed_object)
from vlpa_planning.geo import GeoReference  # noqa: E402
from vlpa_planning.ros_common import LATCHED  # noqa: E402

from bridge_helpers import Vehicle, free_udp_port  # noqa: E402
from signing_vehicle import SigningVehicle  # noqa: E402

SRC = Path(__file__).resolve().parents[2] / 'src'
GEOREF = GeoReference(42.8845, -85.4235, 42.8775, -85.4143, 512, 512)
HOME_PX = (51.2, 51.2)
TARGETS_PX = [(400.0, 400.0), (300.0, 120.0), (120.0, 380.0)]
ORDER = [1, 0, 2]
# A* style legs in pixels: home -> targets[1] -> targets[0] -> targets[2] -> home, with bends
LEGS_PX = [[HOME_PX, (180.0, 60.0), TARGETS_PX[1]],
           [TARGETS_PX[1], (380.0, 250.0), TARGETS_PX[0]],
           [TARGETS_PX[0], (260.0, 430.0), TARGETS_PX[2]],
           [TARGETS_PX[2], (60.0, 200.0), HOME_PX]]
LINK_TIMEOUT_S = 1.5
# upload_fence, upload_rally: MAVSDK's MissionRawServer takes a fence (or rally) upload as the
# mission; the tests with a fence or rally points set them for their pymavlink vehicle
FAST = dict(link_timeout_s=LINK_TIMEOUT_S, item_timeout_s=0.5, command_timeout_s=0.4, retries=2,
            upload_fence=False, upload_rally=False)
TIMEOUT_S = 15.0
LOST_RESPONSE = 'failed to send response'


def make_route(mission_id: str, altitude_m: float = 60.0, code: int = ErrorCode.SUCCESS,
               message: str = '') -> Route:
    lat, lon = GEOREF.pixel_to_latlon(*HOME_PX)
    route = Route(mission_id=mission_id, georef=georef_to_msg(GEOREF),
                  home=NavSatFix(latitude=lat, longitude=lon, altitude=0.0),
                  targets=[pointed_object('building', x, y, GEOREF) for x, y in TARGETS_PX],
                  order=ORDER, closed=True,
                  options=MissionOptions(altitude_m=altitude_m, fly_around=True,
                                         orbit_radius_m=20.0, orbit_turns=1.0,
                                         return_home=True, land=False),
                  error=error(code, message))
    route.header.frame_id = 'map'
    if code == ErrorCode.SUCCESS:
        fill_route_geometry(route, LEGS_PX, GEOREF)
    return route


class Bridge:
    """A bridge node process, a vehicle (by default MAVSDK in its own process), and a client
    node in this process."""

    def __init__(self, tmp: Path, vehicle=None, **params):
        self.namespace = f'/bridge_t{uuid.uuid4().hex[:8]}'
        self.output_root = tmp / 'missions'
        self.log = tmp / 'bridge.log'
        self.vehicle = vehicle if vehicle is not None else Vehicle(free_udp_port())
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(
            [str(SRC / 'vlpa_bridge'), str(SRC / 'vlpa_planning')]
            + ([env['PYTHONPATH']] if env.get('PYTHONPATH') else []))
        args = [f'connection_url:={self.vehicle.url}', f'output_roots:=["{self.output_root}"]']
        args += [f'{name}:={value}' for name, value in {**FAST, **params}.items()]
        with open(self.log, 'w') as out:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'vlpa_bridge.bridge_node', '--ros-args', '-r',
                 f'__ns:={self.namespace}'] + [a for arg in args for a in ('-p', arg)],
                stdout=out, stderr=subprocess.STDOUT, env=env)
        self.node = rclpy.create_node(f'bridge_test_{uuid.uuid4().hex[:6]}',
                                      namespace=self.namespace)
        self.statuses: list[MissionStatus] = []
        self.progress: list[MissionProgress] = []
        self.fixes: list[NavSatFix] = []
        self.states: list[VehicleState] = []
        self.node.create_subscription(MissionStatus, 'mission/status', self.statuses.append,
                                      LATCHED)
        # deep enough for every message of a mission stepped through without spinning
        self.node.create_subscription(MissionProgress, 'mission/progress', self.progress.append,
                                      200)
        self.node.create_subscription(NavSatFix, 'vehicle/fix', self.fixes.append,
                                      qos_profile_sensor_data)
        self.node.create_subscription(VehicleState, 'vehicle/state', self.states.append, LATCHED)
        self.route_pub = self.node.create_publisher(Route, 'route/refined', LATCHED)
        self.clients = {name: self.node.create_client(kind, f'mission/{name}')
                        for name, kind in (('upload', UploadMission), ('clear', ClearMission),
                                           ('start', StartMission))}
        self.wait_for(lambda: any(s.link_up for s in self.statuses),
                      'a status with link_up from the bridge', timeout=30.0)

    def wait_for(self, accept, what: str, timeout: float = TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = accept()
            if found:
                return found
            assert self.process.poll() is None, f'bridge exited:\n{self.log.read_text()}'
            rclpy.spin_once(self.node, timeout_sec=0.05)
        raise AssertionError(f'no {what} within {timeout} s; bridge log:\n'
                             f'{self.log.read_text()[-3000:]}')

    def status(self, mission_id: str, state: int) -> MissionStatus:
        return self.wait_for(
            lambda: next((s for s in self.statuses
                          if s.mission_id == mission_id and s.state == state), None),
            f'status {state} for {mission_id!r}')

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def call(self, name: str, request):
        """Call mission/NAME. Asked once more when the answer was lost: a service that takes a
        request before it has discovered the client's response reader cannot send the answer
        (rclpy warns "failed to send response"; seen on a just-started bridge under load)."""
        client = self.clients[name]
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), f'mission/{name} not served'
        for _ in range(2):
            lost_before = self.log.read_text().count(LOST_RESPONSE)
            future = client.call_async(request)
            rclpy.spin_until_future_complete(self.node, future, timeout_sec=TIMEOUT_S)
            if future.done():
                return future.result()
            log = self.log.read_text()
            if log.count(LOST_RESPONSE) == lost_before:
                break
        raise AssertionError(f'mission/{name}: no answer; bridge log:\n{log[-3000:]}')

    def parameters(self) -> dict:
        """Every parameter of the bridge node: name -> ParameterValue."""
        names = self._call_once(ListParameters, 'bridge/list_parameters',
                                ListParameters.Request()).result.names
        values = self._call_once(GetParameters, 'bridge/get_parameters',
                                 GetParameters.Request(names=names)).values
        return dict(zip(names, values))

    def _call_once(self, kind, name: str, request):
        client = self.node.create_client(kind, name)
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), f'{name} not served'
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=TIMEOUT_S)
        self.node.destroy_client(client)
        assert future.done(), f'{name}: no answer'
        return future.result()

    def set_parameter(self, name: str, value: bool) -> None:
        client = self.node.create_client(SetParameters, 'bridge/set_parameters')
        assert client.wait_for_service(timeout_sec=TIMEOUT_S)
        request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=value))])
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=TIMEOUT_S)
        assert future.result().results[0].successful
        self.node.destroy_client(client)

    def close(self) -> None:
        self.node.destroy_node()
        try:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
                    raise AssertionError('the bridge did not stop within 10 s of SIGINT')
        finally:
            self.vehicle.stop()


@pytest.fixture(scope='module')
def ros():
    rclpy.init()
    yield
    rclpy.shutdown()


@pytest.fixture
def px4(ros, tmp_path):
    """A fresh PX4-convention bridge and MAVSDK vehicle per test: no test depends on
    another's uploads or parameters, in any order."""
    bridge = Bridge(tmp_path, firmware='px4')
    yield bridge
    bridge.close()


def write_tour(bridge: Bridge) -> MissionStatus:
    """Publish the route 'tour' and return its FILES_WRITTEN status."""
    bridge.route_pub.publish(make_route('tour'))
    return bridge.status('tour', MissionStatus.STATE_FILES_WRITTEN)


def upload_tour(bridge: Bridge) -> MissionStatus:
    """Write and upload the route 'tour'; its UPLOADED status."""
    write_tour(bridge)
    response = bridge.call('upload', UploadMission.Request(route=make_route('tour')))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    return bridge.status('tour', MissionStatus.STATE_UPLOADED)


def same_float32(ours: float, theirs: float) -> bool:
    if math.isnan(ours) or math.isnan(theirs):
        return math.isnan(ours) and math.isnan(theirs)
    return math.isclose(ours, theirs, rel_tol=1e-6, abs_tol=1e-6)


def assert_vehicle_holds_the_files(received: list[dict], status: MissionStatus, offset: int):
    """The vehicle's items equal the .plan's exactly (as MISSION_ITEM_INT) and the .waypoints
    rows read by pymavlink's mavwp (8 decimals); `offset` is the vehicle seq of row 1."""
    planned = to_wire(read_plan(status.plan_file), 'ardupilot' if offset else 'px4')
    loader = mavwp.MAVWPLoader()
    rows = loader.load(status.waypoints_file)
    assert len(received) == len(planned) == rows - 1 + offset
    for ours, theirs in zip(planned[offset:], received[offset:]):
        for name in ('seq', 'frame', 'command', 'autocontinue', 'x', 'y'):
            assert getattr(ours, name) == theirs[name], (ours.seq, name)
        for name in ('param1', 'param2', 'param3', 'param4', 'z'):
            assert same_float32(getattr(ours, name), theirs[name]), (ours.seq, name)
        w = loader.wp(theirs['seq'] + 1 - offset)
        assert (w.command, w.frame, w.autocontinue) == \
            (theirs['command'], theirs['frame'], theirs['autocontinue'])
        assert abs(w.x - theirs['x'] / 1e7) <= 1e-7 and abs(w.y - theirs['y'] / 1e7) <= 1e-7
        # ArduPilot stores no param2-4 of these: the file keeps QGC's NaN yaw, the wire sends 0
        unstored = offset and theirs['command'] in (16, 21, 22)
        pairs = ((w.param1, 'param1'), (w.z, 'z')) if unstored else \
            ((w.param1, 'param1'), (w.param2, 'param2'), (w.param3, 'param3'),
             (w.param4, 'param4'), (w.z, 'z'))
        assert all(same_float32(a, theirs[b]) for a, b in pairs)


def test_a_refined_route_becomes_files_and_nothing_is_uploaded(px4):
    route = make_route('tour')
    px4.route_pub.publish(route)
    status = px4.status('tour', MissionStatus.STATE_FILES_WRITTEN)
    assert status.error.code == ErrorCode.SUCCESS and status.link_up
    folder = px4.output_root / 'tour'
    assert status.plan_file == str(folder / 'mission.plan')
    assert status.waypoints_file == str(folder / 'mission.waypoints')

    plan = json.loads(Path(status.plan_file).read_text())
    assert plan['fileType'] == 'Plan' and plan['mission']['version'] == 2
    assert plan['mission']['firmwareType'] == 12            # PX4
    home = GEOREF.pixel_to_latlon(*HOME_PX)
    assert plan['mission']['plannedHomePosition'][:2] == pytest.approx(home, abs=1e-9)
    fence = plan['geoFence']['polygons'][0]['polygon']
    # the tile's corners, fence_margin_m (30 m) out on each side
    for corner, (lat, lon), north, east in ((fence[0], (GEOREF.nw_lat, GEOREF.nw_lon), 1, -1),
                                            (fence[2], (GEOREF.se_lat, GEOREF.se_lon), -1, 1)):
        out_north = Geodesic.WGS84.Inverse(lat, lon, corner[0], lon)
        out_east = Geodesic.WGS84.Inverse(lat, lon, lat, corner[1])
        assert out_north['s12'] == pytest.approx(30.0, abs=0.3)
        assert out_east['s12'] == pytest.approx(30.0, abs=0.3)
        assert (corner[0] - lat) * north > 0 and (corner[1] - lon) * east > 0
    items = plan['mission']['items']
    # take-off, the path after home with each target an orbit of waypoints (PX4), RTL
    per_orbit = ORBIT_WAYPOINTS_PER_TURN + 1
    assert len(items) == status.item_count == \
        1 + len(route.path.poses) - 1 + len(ORDER) * (per_orbit - 1) + 1

    loader = mavwp.MAVWPLoader()
    assert loader.load(status.waypoints_file) == status.item_count + 1
    rows = [loader.wp(i) for i in range(loader.count())]
    assert (rows[0].x, rows[0].y) == pytest.approx(home, abs=1e-8)
    assert (rows[1].command, rows[1].z) == (MAV_CMD_NAV_TAKEOFF, 60.0)
    assert rows[-1].command == MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert all((w.command, w.z) == (MAV_CMD_NAV_WAYPOINT, 60.0) for w in rows[2:-1])
    # the orbit of the target at pose p starts at row 2 + (p - 1) + the earlier orbits' rows
    for done, pose in enumerate(route.target_pose_index):
        start = 2 + pose - 1 + done * (per_orbit - 1)
        circle = rows[start:start + per_orbit - 1]
        centre = (sum(w.x for w in circle) / len(circle), sum(w.y for w in circle) / len(circle))
        assert centre == pytest.approx(GEOREF.pixel_to_latlon(*TARGETS_PX[ORDER[done]]),
                                       abs=1e-6)

    px4.spin_for(1.0)
    assert not [s for s in px4.statuses if s.mission_id == 'tour'
                and s.state in (MissionStatus.STATE_UPLOADING, MissionStatus.STATE_UPLOADED)]
    assert not [e for e in px4.vehicle.events if e['event'] == 'mission']


def test_start_before_any_upload_is_not_ready(px4):
    response = px4.call('start', StartMission.Request())
    assert response.error.code == ErrorCode.NOT_READY, response.error.message
    assert not [e for e in px4.vehicle.events if e['event'] in ('arm', 'mode')]


def test_upload_service_delivers_exactly_the_files_items(px4):
    write_tour(px4)
    response = px4.call('upload', UploadMission.Request(route=make_route('tour')))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    assert 'readback verified' in response.error.message
    status = px4.status('tour', MissionStatus.STATE_UPLOADED)
    assert response.item_count == status.item_count
    assert status.plan_file, 'the upload of the written mission must keep its files'
    received = px4.vehicle.wait_for('mission')
    assert received['result'] == 'SUCCESS'
    assert_vehicle_holds_the_files(received['items'], status, offset=0)
    assert not [e for e in px4.vehicle.events if e['event'] in ('arm', 'mode')]


def test_start_reports_each_step_and_a_parameter_skips_mission_start(px4):
    upload_tour(px4)
    too_far = px4.call('start', StartMission.Request(first_item=10_000))
    assert too_far.error.code == ErrorCode.INVALID_INPUT, too_far.error.message

    # MAVSDK's vehicle arms and switches mode but never answers MAV_CMD_MISSION_START
    started = time.monotonic()
    unanswered = px4.call('start', StartMission.Request())
    assert time.monotonic() - started < (FAST['retries'] + 1) * FAST['command_timeout_s'] + 3
    assert unanswered.error.code == ErrorCode.TIMEOUT, unanswered.error.message
    assert 'mission start' in unanswered.error.message
    assert px4.vehicle.wait_for('arm')['armed'] is True
    assert px4.vehicle.wait_for('mode')['mode'] == 'MISSION'
    # the vehicle's HEARTBEAT says so too, on vehicle/state (MAVSDK's autopilot is generic:
    # its custom mode is read as PX4's, the link's firmware)
    state = px4.wait_for(lambda: next((s for s in reversed(px4.states) if s.armed), None),
                         'an armed vehicle/state')
    assert state.link_up and state.mode == 'MISSION'
    assert not [s for s in px4.statuses if s.state == MissionStatus.STATE_ACTIVE]

    px4.set_parameter('mission_start_command', False)   # PX4 flies on AUTO.MISSION alone
    response = px4.call('start', StartMission.Request(first_item=1))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    assert px4.status('tour', MissionStatus.STATE_ACTIVE).error.code == ErrorCode.SUCCESS


def test_start_reads_the_mission_back_and_does_not_arm_one_changed_behind_its_back(ros, tmp_path):
    bridge = Bridge(tmp_path, firmware='px4', mission_start_command=False)
    try:
        uploaded = bridge.call('upload', UploadMission.Request(route=make_route('ours')))
        assert uploaded.error.code == ErrorCode.SUCCESS, uploaded.error.message
        other = mavutil.mavlink_connection(bridge.vehicle.url, source_system=254)  # another GCS
        try:
            other.wait_heartbeat(timeout=5)
            other.mav.mission_clear_all_send(other.target_system, other.target_component)
            bridge.vehicle.wait_for('clear')
        finally:
            other.close()
        refused = bridge.call('start', StartMission.Request())
        assert refused.error.code == ErrorCode.READBACK_MISMATCH, refused.error.message
        assert 'not arming' in refused.error.message
        assert not [e for e in bridge.vehicle.events if e['event'] in ('arm', 'mode')]
    finally:
        bridge.close()


def step_through(bridge: Bridge, mission_id: str) -> list[MissionProgress]:
    """Complete every item on the vehicle; the progress messages of `mission_id` seen."""
    count = next(s.item_count for s in reversed(bridge.statuses) if s.mission_id == mission_id)
    del bridge.progress[:]
    for _ in range(count):
        bridge.vehicle.command('complete')
        bridge.vehicle.wait_for('completed')
    bridge.wait_for(lambda: any(p.last_reached_seq == count for p in bridge.progress),
                    f'progress reaching row {count}')
    return [p for p in bridge.progress if p.mission_id == mission_id]


def reached_rows(progress: list[MissionProgress]) -> list[int]:
    rows = []
    for p in progress:
        if p.last_reached_seq >= 0 and (not rows or rows[-1] != p.last_reached_seq):
            rows.append(p.last_reached_seq)
    return rows


def mission_lines_m(waypoints_file: str) -> list[float]:
    """The ground length of each row's line, from the mission's .waypoints read by pymavlink's
    mavwp: from home to each row's position in turn, RTL back to home (PX4 orbits are
    waypoints already)."""
    loader = mavwp.MAVWPLoader()
    loader.load(waypoints_file)
    rows = [loader.wp(i) for i in range(loader.count())]
    home = here = (rows[0].x, rows[0].y)
    lines = []
    for row in rows[1:]:
        there = home if row.command == MAV_CMD_NAV_RETURN_TO_LAUNCH else (row.x, row.y)
        lines.append(Geodesic.WGS84.Inverse(*here, *there)['s12'])
        here = there
    return lines


def test_progress_shows_every_reached_row_and_target_in_order(px4):
    """Stepped through on the vehicle: every row in order; the route's targets done in its
    visiting order; flown + remaining is the mission's length measured from its file."""
    status = upload_tour(px4)
    count = status.item_count
    progress = step_through(px4, 'tour')
    assert reached_rows(progress) == list(range(1, count + 1))
    assert all(p.item_count == count for p in progress)
    currents = [p.current_seq for p in progress]
    assert currents == sorted(currents) and currents[-1] == count

    assert all(p.target_count == len(ORDER) for p in progress)
    seen = []
    for p in progress:
        assert list(p.targets_done) == ORDER[:len(p.targets_done)]
        left = ORDER[len(p.targets_done):]
        assert p.next_target == (left[0] if left else -1)
        if not seen or seen[-1] != list(p.targets_done):
            seen.append(list(p.targets_done))
    assert seen == [ORDER[:k] for k in range(len(ORDER) + 1)]
    lines = mission_lines_m(status.waypoints_file)
    for p in progress:
        assert p.distance_flown_m + p.distance_remaining_m == pytest.approx(sum(lines), rel=1e-6)
        assert p.time_remaining_s == pytest.approx(p.distance_remaining_m / 10.0)
    flown = [p.distance_flown_m for p in progress]
    # the last item (RTL) is current at the end: everything before its line is flown
    assert flown == sorted(flown) and flown[-1] >= sum(lines[:-1]) - 0.01  # 8-decimal rows
    # PX4 numbers items from 0: the vehicle's current seq k is row k + 1 (its events come from
    # MAVSDK's callback thread, after the 'completed' ones)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not any(
            e == {'event': 'current', 'seq': count - 1} for e in px4.vehicle.events):
        time.sleep(0.05)
    vehicle_currents = [e['seq'] for e in px4.vehicle.events if e['event'] == 'current']
    assert set(range(1, count + 1)) <= {seq + 1 for seq in vehicle_currents}


def test_vehicle_position_arrives_as_navsatfix(px4):
    fix = px4.wait_for(lambda: px4.fixes[-1] if px4.fixes and math.isfinite(
        px4.fixes[-1].altitude) else None, 'vehicle/fix with a GPS_RAW_INT altitude')
    assert (fix.latitude, fix.longitude) == pytest.approx((42.88, -85.41), abs=1e-7)
    # above the ellipsoid (GPS_RAW_INT), as NavSatFix defines it, not the 300 m above sea level
    assert fix.altitude == pytest.approx(266.0, abs=0.01)
    assert fix.status.status == fix.status.STATUS_FIX
    assert fix.position_covariance_type == fix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert list(fix.position_covariance[::4]) == pytest.approx([0.64, 0.64, 2.25], abs=1e-3)


def test_the_vehicles_home_position_arrives_latched(px4):
    homes = []
    sub = px4.node.create_subscription(HomePosition, 'vehicle/home', homes.append, LATCHED)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not homes and time.monotonic() < deadline:
            rclpy.spin_once(px4.node, timeout_sec=0.1)
    finally:
        px4.node.destroy_subscription(sub)
    assert homes, 'no vehicle/home'
    home = homes[-1]
    assert (home.latitude, home.longitude) == pytest.approx((42.88, -85.41), abs=1e-6)


def test_without_gps_raw_int_a_fix_has_no_altitude_rather_than_one_above_sea_level():
    from vlpa_bridge.bridge_node import navsat_fix
    from vlpa_bridge.link import GpsFix, VehiclePosition
    fused = VehiclePosition(42.88, -85.41, 300.0, 100.0, (0.0, 0.0, 0.0), 90.0, 1000)
    fix = navsat_fix(fused)
    assert math.isnan(fix.altitude) and fix.status.status == fix.status.STATUS_FIX
    no_fix = navsat_fix(replace(fused, gps=GpsFix(1, 0, None, None, None)))
    assert no_fix.status.status == no_fix.status.STATUS_NO_FIX and math.isnan(no_fix.altitude)
    assert no_fix.position_covariance_type == no_fix.COVARIANCE_TYPE_UNKNOWN


def test_failed_and_too_high_routes_fail_with_their_code_and_the_node_keeps_serving(px4):
    tour = read_waypoints(upload_tour(px4).waypoints_file)
    px4.route_pub.publish(make_route('unreachable', code=ErrorCode.NO_VALID_PATH,
                                     message='leg [1] has no path'))
    failed = px4.status('unreachable', MissionStatus.STATE_FAILED)
    assert failed.error.code == ErrorCode.NO_VALID_PATH
    assert failed.error.message == 'leg [1] has no path'
    assert not (px4.output_root / 'unreachable').exists()
    assert not failed.plan_file and not failed.waypoints_file

    px4.route_pub.publish(make_route('too_high', altitude_m=200.0))
    high = px4.status('too_high', MissionStatus.STATE_FAILED)
    assert high.error.code == ErrorCode.LIMIT_VIOLATION and '120' in high.error.message
    assert not (px4.output_root / 'too_high').exists()
    refused = px4.call('upload', UploadMission.Request(route=make_route('too_high', 200.0)))
    assert refused.error.code == ErrorCode.LIMIT_VIOLATION
    refused = px4.call('upload', UploadMission.Request(route=make_route(
        'unreachable', code=ErrorCode.NO_VALID_PATH)))
    assert refused.error.code == ErrorCode.INVALID_MISSION
    high_file = px4.output_root / 'high.waypoints'
    write_waypoints(high_file, replace(tour, items=tuple(replace(i, alt=150.0)
                                                         for i in tour.items)))
    refused = px4.call('upload', UploadMission.Request(file=str(high_file)))
    assert refused.error.code == ErrorCode.LIMIT_VIOLATION, refused.error.message
    refused = px4.call('upload', UploadMission.Request(file=str(high_file), timeout_s=-1.0))
    assert refused.error.code == ErrorCode.INVALID_INPUT and 'timeout_s' in refused.error.message
    # refused before any traffic: the vehicle still holds the verified tour
    still = px4.call('start', StartMission.Request(first_item=10_000))
    assert still.error.code == ErrorCode.INVALID_INPUT, still.error.message

    px4.route_pub.publish(make_route('after_errors'))
    after = px4.status('after_errors', MissionStatus.STATE_FILES_WRITTEN)
    assert Path(after.plan_file).is_file() and Path(after.waypoints_file).is_file()
    uploads = [e for e in px4.vehicle.events if e['event'] == 'mission']
    assert len(uploads) == 1, 'no upload beyond the one asked for'


def test_a_route_naming_a_folder_outside_the_roots_writes_nothing(px4, tmp_path):
    """Any DDS peer can publish a route: the bridge writes only under its output_roots."""
    outside = tmp_path / 'not_a_root'
    route = make_route('stranger')
    route.output_dir = str(outside / 'mission')
    px4.route_pub.publish(route)
    refused = px4.status('stranger', MissionStatus.STATE_FAILED)
    assert refused.error.code == ErrorCode.INVALID_INPUT
    assert 'outside the allowed output roots' in refused.error.message
    assert not outside.exists() and not refused.plan_file


@pytest.fixture
def tiny_disk(tmp_path):
    """A 256 KiB tmpfs (needs the right to mount; skipped without it)."""
    mount = tmp_path / 'tiny'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=256k', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    yield mount
    subprocess.run(['umount', '-l', str(mount)], check=True)


def _fill(folder: Path) -> Path:
    filler = folder / 'filler'
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        while os.write(fd, b'\0' * 4096):
            pass
    except OSError:  # ENOSPC: the disk is full
        pass
    finally:
        os.close(fd)
    return filler


def test_a_full_disk_fails_with_file_error_and_keeps_the_previous_files(ros, tmp_path, tiny_disk):
    bridge = Bridge(tmp_path, firmware='px4', output_roots=[str(tiny_disk)])
    try:
        first = make_route('first')
        first.output_dir = str(tiny_disk / 'mission')
        bridge.route_pub.publish(first)
        written = bridge.status('first', MissionStatus.STATE_FILES_WRITTEN)
        before = {f: Path(f).read_bytes() for f in (written.plan_file, written.waypoints_file)}
        filler = _fill(tiny_disk)
        second = make_route('second', altitude_m=80.0)
        second.output_dir = first.output_dir
        bridge.route_pub.publish(second)
        failed = bridge.status('second', MissionStatus.STATE_FAILED)
        assert failed.error.code == ErrorCode.FILE_ERROR, failed.error.message
        assert {f: Path(f).read_bytes() for f in before} == before
        assert sorted(os.listdir(first.output_dir)) == ['mission.plan', 'mission.waypoints']
        filler.unlink()
        third = make_route('third', altitude_m=80.0)
        third.output_dir = first.output_dir
        bridge.route_pub.publish(third)
        bridge.status('third', MissionStatus.STATE_FILES_WRITTEN)
        assert Path(written.plan_file).read_bytes() != before[written.plan_file]
    finally:
        bridge.close()


def test_upload_of_a_waypoints_file(px4):
    px4.route_pub.publish(make_route('written'))
    written = px4.status('written', MissionStatus.STATE_FILES_WRITTEN)
    response = px4.call('upload', UploadMission.Request(file=written.waypoints_file))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    status = px4.status(written.waypoints_file, MissionStatus.STATE_UPLOADED)
    assert status.waypoints_file == written.waypoints_file and not status.plan_file
    received = px4.vehicle.wait_for('mission')['items']
    assert len(received) == response.item_count == written.item_count
    loader = mavwp.MAVWPLoader()
    loader.load(written.waypoints_file)
    assert [(e['command'], e['x']) for e in received] == \
        [(loader.wp(i).command, round(loader.wp(i).x * 1e7)) for i in range(1, loader.count())]
    missing = px4.call('upload', UploadMission.Request(file=str(px4.output_root / 'nope.plan')))
    assert missing.error.code == ErrorCode.FILE_ERROR and 'nope.plan' in missing.error.message


def test_clear_then_start_is_not_ready(px4):
    uploaded = upload_tour(px4).mission_id
    response = px4.call('clear', ClearMission.Request())
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    px4.vehicle.wait_for('clear')
    # the files remain, the vehicle is empty
    assert px4.status(uploaded, MissionStatus.STATE_FILES_WRITTEN).error.code == 0
    assert px4.call('start', StartMission.Request()).error.code == ErrorCode.NOT_READY


def wait_link(bridge: Bridge, up: bool, timeout: float) -> MissionStatus:
    """The latest status, once it says link_up `up` (an older one saying so does not count)."""
    return bridge.wait_for(lambda: bridge.statuses[-1] if bridge.statuses
                           and bridge.statuses[-1].link_up == up else None,
                           f'a status with link_up {up}', timeout=timeout)


def test_vehicle_killed_is_link_lost_within_the_timeout_and_recovers(px4):
    before = px4.statuses[-1]
    assert before.link_up and before.error.code == ErrorCode.SUCCESS
    killed = time.monotonic()
    px4.vehicle.kill()
    lost = wait_link(px4, False, LINK_TIMEOUT_S + 2.0)
    latency = time.monotonic() - killed
    print(f'link lost reported {latency:.2f} s after the kill (link_timeout_s '
          f'{LINK_TIMEOUT_S})')
    assert latency < LINK_TIMEOUT_S + 1.0
    assert lost.error.code == ErrorCode.LINK_LOST and lost.error.name == 'LINK_LOST'
    assert (lost.mission_id, lost.state) == (before.mission_id, before.state)

    px4.vehicle = Vehicle(px4.vehicle.port)   # the vehicle comes back on the same port
    back = wait_link(px4, True, TIMEOUT_S)
    assert (back.mission_id, back.state) == (before.mission_id, before.state)
    assert back.error.code == ErrorCode.SUCCESS, 'LINK_LOST must go with the link'

    px4.vehicle.kill()
    wait_link(px4, False, LINK_TIMEOUT_S + 2.0)
    upload = px4.call('upload', UploadMission.Request(route=make_route('tour')))
    assert upload.error.code == ErrorCode.LINK_LOST
    assert px4.status('tour', MissionStatus.STATE_FAILED).error.code == ErrorCode.LINK_LOST
    assert px4.call('clear', ClearMission.Request()).error.code == ErrorCode.LINK_LOST
    assert px4.call('start', StartMission.Request()).error.code == ErrorCode.NOT_READY


def test_after_link_loss_the_mission_is_read_back_and_never_overwritten(ros, tmp_path):
    """The pymavlink vehicle comes back on the same port: first holding our mission (progress
    goes on), then after a 'reboot' holding another one, which the bridge reports and leaves."""
    port = free_udp_port()
    bridge = Bridge(tmp_path, vehicle=SigningVehicle(port, firmware='px4'), firmware='px4')
    try:
        upload = bridge.call('upload', UploadMission.Request(route=make_route('kept')))
        assert upload.error.code == ErrorCode.SUCCESS, upload.error.message
        ours = bridge.vehicle.mission

        for held in (ours, ours[:2]):
            bridge.vehicle.stop()
            wait_link(bridge, False, LINK_TIMEOUT_S + 2.0)
            bridge.vehicle = SigningVehicle(port, firmware='px4')
            bridge.vehicle.mission = held
            wait_link(bridge, True, TIMEOUT_S)
            assert bridge.vehicle.wait_for(lambda v: 'MISSION_REQUEST_LIST' in v.accepted), \
                'the bridge did not read the mission back'
            if held is ours:
                bridge.wait_for(lambda: 'still holds it' in bridge.log.read_text(),
                                'the readback after the link came back')
                assert bridge.statuses[-1].state == MissionStatus.STATE_UPLOADED
                assert bridge.statuses[-1].error.code == ErrorCode.SUCCESS
        lost = bridge.status('kept', MissionStatus.STATE_FAILED)
        assert lost.error.code == ErrorCode.READBACK_MISMATCH
        assert 'no longer holds this mission' in lost.error.message
        assert bridge.vehicle.mission == ours[:2] and bridge.vehicle.uploads == []
        refused = bridge.call('start', StartMission.Request())
        assert refused.error.code == ErrorCode.NOT_READY, refused.error.message
    finally:
        bridge.close()


def test_ardupilot_auto_upload_and_home_at_seq_zero(ros, tmp_path):
    bridge = Bridge(tmp_path, firmware='ardupilot', auto_upload=True)
    try:
        stale = make_route('stale')  # stamped 0: before the node started, e.g. latched history
        bridge.route_pub.publish(stale)
        assert bridge.status('stale', MissionStatus.STATE_FILES_WRITTEN).plan_file
        route = make_route('auto')
        route.header.stamp = bridge.node.get_clock().now().to_msg()
        bridge.route_pub.publish(route)
        bridge.status('auto', MissionStatus.STATE_FILES_WRITTEN)
        status = bridge.status('auto', MissionStatus.STATE_UPLOADED)
        received = bridge.vehicle.wait_for('mission')['items']
        assert received[0]['seq'] == 0 and received[0]['frame'] == 0   # home
        assert_vehicle_holds_the_files(received, status, offset=1)
        assert [e['event'] for e in bridge.vehicle.events].count('mission') == 1, \
            'the stale route was uploaded too'

        # first_item 0 is row 1 (ArduPilot seq 1); MAVSDK's vehicle type (GENERIC) has no
        # ArduPilot AUTO mode, so nothing is armed and no mode sent
        start = bridge.call('start', StartMission.Request(first_item=0))
        assert start.error.code == ErrorCode.INVALID_INPUT, start.error.message
        assert 'mission mode' in start.error.message
        assert not [e for e in bridge.vehicle.events if e['event'] in ('arm', 'mode')]
        bridge.vehicle.wait_for('current', where=lambda e: e['seq'] == 1)

        progress = step_through(bridge, 'auto')
        assert reached_rows(progress) == list(range(1, status.item_count + 1))
        assert progress[-1].current_seq == status.item_count
    finally:
        bridge.close()


def amsl_route(mission_id: str, altitude_m: float, home_alt: float) -> Route:
    route = make_route(mission_id, altitude_m)
    route.options.altitude_frame = MissionOptions.ALTITUDE_AMSL
    route.home.altitude = home_alt
    return route


def test_amsl_routes_need_a_home_altitude_and_stay_above_home(px4):
    # the bridge's home_alt_amsl_m is unset here: only the route's home altitude counts
    px4.route_pub.publish(amsl_route('amsl_no_home', 80.0, math.nan))
    unknown = px4.status('amsl_no_home', MissionStatus.STATE_FAILED)
    assert unknown.error.code == ErrorCode.INVALID_INPUT
    assert 'home_alt_amsl_m' in unknown.error.message, unknown.error.message

    px4.route_pub.publish(amsl_route('amsl_underground', 80.0, 259.0))
    under = px4.status('amsl_underground', MissionStatus.STATE_FAILED)
    assert under.error.code == ErrorCode.LIMIT_VIOLATION
    assert '179.0 m below home' in under.error.message, under.error.message

    px4.route_pub.publish(amsl_route('amsl_ok', 319.0, 259.0))
    mission = read_waypoints(px4.status('amsl_ok', MissionStatus.STATE_FILES_WRITTEN)
                             .waypoints_file)
    assert mission.home_alt_amsl == 259.0
    assert {item.frame for item in mission.items if item.command != 20} == {0}
    assert max(item.alt for item in mission.items) == 319.0


def test_a_signed_link_reads_its_key_from_a_file_and_shows_it_nowhere(ros, tmp_path):
    """The node takes only the key file's path; its upload is signed (the vehicle verifies
    every frame), and neither its parameters nor its log hold the key."""
    key = os.urandom(32)
    key_path = tmp_path / 'signing.key'
    descriptor = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, 'w') as handle:
        handle.write(key.hex())
    vehicle = SigningVehicle(free_udp_port(), key, firmware='px4')
    bridge = Bridge(tmp_path, vehicle=vehicle, firmware='px4', signing_key_file=str(key_path),
                    upload_fence=True)
    try:
        response = bridge.call('upload', UploadMission.Request(route=make_route('signed')))
        assert response.error.code == ErrorCode.SUCCESS, response.error.message
        assert len(vehicle.mission) == response.item_count > 0
        # the geofence went first: the tile, 30 m (fence_margin_m) out from its NW/SE corners
        assert vehicle.uploads[:2] == [mavutil.mavlink.MAV_MISSION_TYPE_FENCE,
                                       mavutil.mavlink.MAV_MISSION_TYPE_MISSION]
        assert [(item.command, item.param1) for item in vehicle.fence] == [(5001, 4.0)] * 4
        for item, (lat, lon) in ((vehicle.fence[0], (GEOREF.nw_lat, GEOREF.nw_lon)),
                                 (vehicle.fence[2], (GEOREF.se_lat, GEOREF.se_lon))):
            out = Geodesic.WGS84.Inverse(lat, lon, item.x / 1e7, item.y / 1e7)['s12']
            assert out == pytest.approx(30.0 * math.sqrt(2.0), abs=0.5)
        assert vehicle.dropped == []
        assert vehicle.signing.goodsig_count == len(vehicle.accepted)
        parameters = bridge.parameters()
    finally:
        bridge.close()
    assert parameters['signing_key_file'].string_value == str(key_path)
    shown = str(parameters) + bridge.log.read_text()
    assert 'MAVLink link on' in shown
    for form in (key.hex(), key.hex().upper(), repr(key)[2:-1]):
        assert form not in shown


def test_obstacles_and_rally_reach_the_plan_file_and_the_vehicle(ros, tmp_path):
    """A lake outline (make_tile's ground truth, shrunk and moved between the legs) and a tower
    known only as a point become exclusion zones, home the rally point: in the .plan and on a
    pymavlink vehicle (MAVSDK's MissionRawServer takes fence and rally uploads as the
    mission), read back. A route with a leg into an obstacle is refused."""
    lake = make_tile(1)[1].lakes[0].astype(float)
    lake = (lake - lake.mean(axis=0)) * 0.7 + (240.0, 250.0)
    tower_px = (200.0, 150.0)
    route = make_route('fenced')
    route.obstacles = [pointed_object('lake', 240.0, 250.0, GEOREF, region=lake),
                       pointed_object('tower', *tower_px, GEOREF)]
    vehicle = SigningVehicle(free_udp_port(), firmware='px4')
    bridge = Bridge(tmp_path, vehicle=vehicle, firmware='px4', upload_fence=True,
                    upload_rally=True, fence_max_vertices=10)
    try:
        bridge.route_pub.publish(route)
        status = bridge.status('fenced', MissionStatus.STATE_FILES_WRITTEN)
        response = bridge.call('upload', UploadMission.Request(route=route))
        assert response.error.code == ErrorCode.SUCCESS, response.error.message
        assert 'rally points verified (1 items)' in response.error.message

        crossing = make_route('crossing')
        crossing.obstacles = [pointed_object('lake', 240.0, 90.0, GEOREF, region=[
            (230.0, 80.0), (250.0, 80.0), (250.0, 100.0), (230.0, 100.0)])]
        bridge.route_pub.publish(crossing)
        refused = bridge.status('crossing', MissionStatus.STATE_FAILED)
    finally:
        bridge.close()
        vehicle.stop()
    plan = json.loads(Path(status.plan_file).read_text())
    inclusion, exclusion = plan['geoFence']['polygons']
    assert inclusion['inclusion'] is True and len(inclusion['polygon']) == 4
    assert exclusion['inclusion'] is False and 3 <= len(exclusion['polygon']) <= 10 < len(lake)
    (circle,) = plan['geoFence']['circles']
    radius = math.ceil(28.0 * max(GEOREF.metres_per_pixel()))
    assert circle == {'circle': {'center': list(GEOREF.pixel_to_latlon(*tower_px)),
                                 'radius': float(radius)}, 'inclusion': False, 'version': 1}
    home = GEOREF.pixel_to_latlon(*HOME_PX)
    assert plan['rallyPoints'] == {'points': [[*home, 60.0]], 'version': 2}
    # the vehicle holds what the file says
    vertices = inclusion['polygon'] + exclusion['polygon']
    commands = [5001] * 4 + [5002] * len(exclusion['polygon']) + [5004]
    held = [(item.command, item.x, item.y) for item in vehicle.fence]
    assert held == [(command, round(lat * 1e7), round(lon * 1e7)) for command, (lat, lon)
                    in zip(commands, vertices + [circle['circle']['center']])]
    assert vehicle.fence[-1].param1 == float(radius)
    assert [(p.command, p.x, p.y, p.z) for p in vehicle.rally] == \
        [(5100, round(home[0] * 1e7), round(home[1] * 1e7), 60.0)]
    assert refused.error.code == ErrorCode.LIMIT_VIOLATION
    assert 'enters obstacle 0 (lake)' in refused.error.message, refused.error.message
