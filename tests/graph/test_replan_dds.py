"""Re-planning in flight over real DDS: the mission node and the bridge in their own processes,
the MAVSDK vehicle in another. A mission is uploaded, the vehicle steps through its first
target and moves on, an obstacle comes in on `mission/replan`: the vehicle then holds the new
mission (its lines clear of the obstacle, the done target not in it, every other one once) with
the item after its take-off current, or, with replan_confirm, nothing changes on the vehicle
until the operator uploads the written mission (the bridge auto-uploads routes, but never a
re-planned one).

One graph and vehicle for the module; each test flies a mission of its own from the start, so
they pass in any order. Every re-plan carries the stamps of the progress and fix this test saw
last: the mission node hears them on its own time and waits for them (ReplanMission.srv)."""
import math
import os
import signal
import subprocess
import sys
import time
import uuid

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import NavSatFix
from vlpa_interfaces.msg import (ErrorCode, GeoObstacle, MissionOptions, MissionProgress,
                                 MissionStatus, Route)
from vlpa_interfaces.srv import ReplanMission, UploadMission
from vlpa_planning.conversions import error, fill_route_geometry, georef_to_msg, pointed_object
from vlpa_planning.geo import GeoReference
from vlpa_planning.ros_common import LATCHED

from bridge.bridge_helpers import Vehicle, free_udp_port

GEOREF = GeoReference(42.8845, -85.4235, 42.8775, -85.4143, 512, 512)
HOME_PX = (51.2, 51.2)
TARGETS_PX = [(150.0, 100.0), (420.0, 120.0), (430.0, 400.0), (150.0, 420.0)]
# the vehicle, a quarter of the way from target 0 to target 1 (target 0 done)
VEHICLE_PX = (217.5, 105.0)
# across the straight line from the vehicle to target 1
WALL_PX = [(300.0, 40.0), (330.0, 40.0), (330.0, 300.0), (300.0, 300.0)]
TIMEOUT_S = 20.0
WAYPOINT, RTL = 16, 20


def latlon(p):
    return GEOREF.pixel_to_latlon(*p)


def make_route(mission_id: str) -> Route:
    lat, lon = latlon(HOME_PX)
    route = Route(mission_id=mission_id, georef=georef_to_msg(GEOREF),
                  home=NavSatFix(latitude=lat, longitude=lon, altitude=0.0),
                  targets=[pointed_object('building', x, y, GEOREF) for x, y in TARGETS_PX],
                  order=[0, 1, 2, 3], closed=True,
                  options=MissionOptions(altitude_m=60.0, return_home=True),
                  error=error())
    route.header.frame_id = 'map'
    stops = [HOME_PX] + TARGETS_PX + [HOME_PX]
    fill_route_geometry(route, list(zip(stops, stops[1:])), GEOREF)
    return route


def wall(*extra) -> GeoObstacle:
    lats, lons = zip(*(latlon(p) for p in WALL_PX))
    return GeoObstacle(label='crane', latitudes=list(lats) + list(extra),
                       longitudes=list(lons) + list(extra))


def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def crosses(p, q, polygon) -> bool:
    """Whether segment pq enters the polygon (an end inside, or an edge crossed)."""
    def inside(pt):
        x0, y0 = polygon[0]
        x1, y1 = polygon[2]
        return min(x0, x1) <= pt[0] <= max(x0, x1) and min(y0, y1) <= pt[1] <= max(y0, y1)
    if inside(p) or inside(q):
        return True
    for a, b in zip(polygon, polygon[1:] + polygon[:1]):
        if (_cross(a, b, p) > 0) != (_cross(a, b, q) > 0) and \
                (_cross(p, q, a) > 0) != (_cross(p, q, b) > 0):
            return True
    return False


class Flight:
    """The bridge and the mission node in a namespace of their own, the vehicle, and a client
    node here."""

    def __init__(self, tmp):
        self.namespace = f'/replan_t{uuid.uuid4().hex[:6]}'
        self.vehicle = Vehicle(free_udp_port())
        self.logs = {name: tmp / f'{name}.log' for name in ('bridge', 'mission')}
        roots = f'output_roots:=["{tmp}"]'
        params = {
            'bridge': [f'connection_url:={self.vehicle.url}', roots, 'firmware:=px4',
                       'upload_fence:=false', 'upload_rally:=false', 'auto_upload:=true',
                       'link_timeout_s:=1.5', 'item_timeout_s:=0.5', 'retries:=2'],
            'mission': [roots]}
        modules = {'bridge': 'vlpa_bridge.bridge_node', 'mission': 'vlpa_bringup.mission_node'}
        self.processes = {}
        for name, module in modules.items():
            with open(self.logs[name], 'w') as out:
                self.processes[name] = subprocess.Popen(
                    [sys.executable, '-m', module, '--ros-args', '-r',
                     f'__ns:={self.namespace}'] + [a for p in params[name] for a in ('-p', p)],
                    stdout=out, stderr=subprocess.STDOUT)
        self.node = rclpy.create_node('replan_test', namespace=self.namespace)
        self.statuses, self.progress, self.fixes = [], [], []
        self.node.create_subscription(MissionStatus, 'mission/status', self.statuses.append,
                                      LATCHED)
        self.node.create_subscription(MissionProgress, 'mission/progress', self.progress.append,
                                      100)
        self.node.create_subscription(NavSatFix, 'vehicle/fix', self.fixes.append,
                                      qos_profile_sensor_data)
        self.route_pub = self.node.create_publisher(Route, 'route/refined', LATCHED)
        self.upload = self.node.create_client(UploadMission, 'mission/upload')
        self.replan = self.node.create_client(ReplanMission, 'mission/replan')
        # the mission node loads the planner's compiled kernels first (compiles them, once)
        for client in (self.upload, self.replan):
            assert client.wait_for_service(timeout_sec=90.0), \
                f'{client.srv_name} not served:\n{self.log()}'

    def log(self) -> str:
        return '\n'.join(f'--- {n}\n{p.read_text()[-3000:]}' for n, p in self.logs.items())

    def wait_for(self, accept, what: str, timeout: float = TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = accept()
            if found:
                return found
            for name, process in self.processes.items():
                assert process.poll() is None, f'{name} exited:\n{self.log()}'
            rclpy.spin_once(self.node, timeout_sec=0.05)
        raise AssertionError(f'no {what} within {timeout} s:\n{self.log()}')

    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), f'{client.srv_name} not served'
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=TIMEOUT_S)
        assert future.done(), f'{client.srv_name}: no answer:\n{self.log()}'
        return future.result()

    def status(self, mission_id: str, state: int) -> MissionStatus:
        return self.wait_for(lambda: next((s for s in self.statuses if s.mission_id == mission_id
                                           and s.state == state), None),
                             f'status {state} of {mission_id}')

    def set_parameter(self, name: str, value: ParameterValue) -> None:
        client = self.node.create_client(SetParameters, 'mission/set_parameters')
        response = self.call(client, SetParameters.Request(parameters=[Parameter(
            name=name, value=value)]))
        assert response.results[0].successful
        self.node.destroy_client(client)

    def set_confirm(self, value: bool) -> None:
        self.set_parameter('replan_confirm', ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=value))

    def set_fix_max_age(self, seconds: float) -> None:
        self.set_parameter('replan_fix_max_age_s', ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=seconds))

    def set_wait(self, seconds: float) -> None:
        self.set_parameter('replan_wait_s', ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=seconds))

    def request(self, mission_id: str, **fields) -> ReplanMission.Request:
        """A re-plan of `mission_id` from the latest progress and fix heard here."""
        return ReplanMission.Request(mission_id=mission_id,
                                     progress_stamp=self.progress[-1].header.stamp,
                                     fix_stamp=self.fixes[-1].header.stamp, **fields)

    def fly(self, mission_id: str) -> None:
        """`mission_id` on the vehicle from its start, the take-off and target 0 done, the
        vehicle a quarter of the way on to target 1; re-plans uploaded, fixes of 3 s used."""
        self.set_confirm(False)
        self.set_fix_max_age(3.0)
        self.set_wait(5.0)
        route = make_route(mission_id)
        self.route_pub.publish(route)
        self.status(mission_id, MissionStatus.STATE_FILES_WRITTEN)
        # row 1 current: the vehicle starts it over whatever it flew before
        answer = self.call(self.upload, UploadMission.Request(route=route, current_item=1))
        assert answer.error.code == ErrorCode.SUCCESS and 'current' in answer.error.message, \
            answer.error.message
        self.wait_for(lambda: any(p.mission_id == mission_id for p in self.progress),
                      f'progress of {mission_id}')
        for _ in range(2):   # the take-off, then target 0
            self.vehicle.command('complete')
            self.vehicle.wait_for('completed')
        self.wait_for(lambda: any(p.mission_id == mission_id and list(p.targets_done) == [0]
                                  for p in self.progress), 'progress with target 0 done')
        lat, lon = latlon(VEHICLE_PX)
        self.vehicle.command(f'goto {lat} {lon}')
        self.wait_for(lambda: self.fixes and math.isclose(self.fixes[-1].latitude, lat,
                                                          abs_tol=1e-7), 'the moved vehicle')

    def close(self) -> None:
        self.node.destroy_node()
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes.values():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self.vehicle.stop()


@pytest.fixture(scope='module')
def flight(tmp_path_factory):
    rclpy.init()
    flight = Flight(tmp_path_factory.mktemp('replan'))
    try:
        yield flight
    finally:
        flight.close()
        rclpy.shutdown()


def flown_lines(items):
    """(from, to) pixel segments the vehicle flies from row 2 on (row 1, the take-off at home,
    is skipped by the re-planned mission), RTL back home."""
    points = []
    for item in items[1:]:
        if item['command'] == WAYPOINT:
            points.append(GEOREF.latlon_to_pixel(item['x'] / 1e7, item['y'] / 1e7))
        elif item['command'] == RTL:
            points.append(HOME_PX)
    return list(zip(points, points[1:]))


def new_mission_event(vehicle, count_before: int) -> dict:
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        taken = [e for e in vehicle.events if e['event'] == 'mission']
        if len(taken) > count_before:
            return taken[-1]
        time.sleep(0.05)
    raise AssertionError('the vehicle took no new mission')


def assert_flies_around_the_wall(vehicle, count_before: int) -> None:
    """The vehicle took a new mission, never cleared: row 2 where the vehicle was, home at its
    end, no line across the wall, target 0 (done) left out and each other target once."""
    taken = new_mission_event(vehicle, count_before)
    assert taken['result'] == 'SUCCESS'
    items = taken['items']
    assert items[1]['command'] == WAYPOINT   # row 2: where the vehicle was
    assert GEOREF.latlon_to_pixel(items[1]['x'] / 1e7, items[1]['y'] / 1e7) == \
        pytest.approx(VEHICLE_PX, abs=0.05)
    lines = flown_lines(items)
    assert lines[-1][1] == HOME_PX
    crossing = [line for line in lines if crosses(*line, WALL_PX)]
    assert not crossing, crossing
    positions = [GEOREF.latlon_to_pixel(i['x'] / 1e7, i['y'] / 1e7) for i in items
                 if i['command'] == WAYPOINT]
    for k, target in enumerate(TARGETS_PX):
        visits = sum(math.dist(p, target) < 0.05 for p in positions)
        assert visits == (0 if k == 0 else 1), (k, visits)
    assert not [e for e in vehicle.events if e['event'] == 'clear']


def missions_taken(vehicle) -> int:
    return len([e for e in vehicle.events if e['event'] == 'mission'])


def mission_name(stem: str) -> str:
    return f'{stem}_{uuid.uuid4().hex[:6]}'


def test_in_flight_an_obstacle_re_plans_the_targets_left_onto_the_vehicle(flight):
    survey = mission_name('survey')
    flight.fly(survey)
    lat, lon = latlon(VEHICLE_PX)
    before = missions_taken(flight.vehicle)

    # bad input first: explicit codes, nothing sent to the vehicle
    for request, code, words in (
            (flight.request('nope', obstacles=[wall()]), ErrorCode.INVALID_INPUT,
             'unknown mission'),
            (flight.request(survey, obstacles=[wall(math.nan)]), ErrorCode.INVALID_INPUT,
             'vertex 4'),
            (flight.request(survey, obstacles=[GeoObstacle(
                latitudes=[lat], longitudes=[lon], radius_m=30.0)]),
             ErrorCode.START_OCCUPIED, 'inside new obstacle 0'),
            (flight.request(survey, drop_targets=[9]), ErrorCode.INVALID_INPUT, '[9]')):
        response = flight.call(flight.replan, request)
        assert response.error.code == code and words in response.error.message, \
            response.error.message
        assert not response.uploaded
    flight.set_fix_max_age(1e-6)   # the fix is older than that however soon it is used
    stale = flight.call(flight.replan, flight.request(survey))
    assert stale.error.code == ErrorCode.NOT_READY and 's old' in stale.error.message, \
        stale.error.message
    flight.set_fix_max_age(3.0)
    # what the caller saw is awaited; a progress or fix from the future never comes
    flight.set_wait(0.5)
    future = Time(sec=flight.fixes[-1].header.stamp.sec + 3600)
    for stamp, topic in (('progress_stamp', 'mission/progress'), ('fix_stamp', 'vehicle/fix')):
        request = flight.request(survey)
        setattr(request, stamp, future)
        unseen = flight.call(flight.replan, request)
        assert unseen.error.code == ErrorCode.NOT_READY and \
            f'the {topic} the caller saw' in unseen.error.message and \
            'within 0.5 s (replan_wait_s)' in unseen.error.message, unseen.error.message
    flight.set_wait(5.0)
    assert missions_taken(flight.vehicle) == before

    response = flight.call(flight.replan, flight.request(survey, obstacles=[wall()]))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message + flight.log()
    assert response.uploaded and response.continue_item == 2
    assert list(response.targets_done) == [0]
    assert sorted(response.route.order) == [1, 2, 3]
    assert response.route.replanned_from == survey
    new_id = response.new_mission_id
    assert new_id and new_id != survey
    flight.status(new_id, MissionStatus.STATE_UPLOADED)

    assert_flies_around_the_wall(flight.vehicle, before)
    # PX4 numbers items from 0: row 2 is seq 1
    flight.vehicle.wait_for('current', where=lambda e: e['seq'] == 1)
    flight.wait_for(lambda: any(p.mission_id == new_id and p.current_seq == 2
                                for p in flight.progress), 'progress of the new mission')
    # the vehicle flies the new mission now: the old one is not re-planned again
    again = flight.call(flight.replan, flight.request(survey))
    assert again.error.code == ErrorCode.NOT_READY and \
        f'reports progress of {new_id}' in again.error.message, again.error.message


def test_with_replan_confirm_the_new_mission_waits_for_the_operator(flight):
    survey = mission_name('confirm')
    flight.fly(survey)
    flight.set_confirm(True)
    before = missions_taken(flight.vehicle)
    response = flight.call(flight.replan, flight.request(survey, drop_targets=[2]))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    assert not response.uploaded and response.continue_item == 2
    assert list(response.targets_done) == [0]
    assert sorted(response.route.order) == [1, 3]
    written = flight.status(response.new_mission_id, MissionStatus.STATE_FILES_WRITTEN)
    assert os.path.exists(written.plan_file)
    flight.wait_for(lambda: f'mission {response.new_mission_id}: not auto-uploaded' in
                    flight.logs['bridge'].read_text(), 'the bridge keeping the re-plan')
    # written, not flown: the vehicle still flies (and reports progress of) the first
    not_flown = flight.call(flight.replan, flight.request(response.new_mission_id))
    assert not_flown.error.code == ErrorCode.NOT_READY and \
        f'reports progress of {survey}' in not_flown.error.message, not_flown.error.message

    past = flight.call(flight.upload, UploadMission.Request(route=response.route,
                                                            current_item=99))
    assert past.error.code == ErrorCode.INVALID_INPUT and 'rows 1..' in past.error.message
    assert missions_taken(flight.vehicle) == before, 'nothing goes to the vehicle unasked'
    answer = flight.call(flight.upload, UploadMission.Request(
        route=response.route, current_item=response.continue_item))
    assert answer.error.code == ErrorCode.SUCCESS, answer.error.message
    assert 'current' in answer.error.message
    taken = new_mission_event(flight.vehicle, before)
    positions = [GEOREF.latlon_to_pixel(i['x'] / 1e7, i['y'] / 1e7) for i in taken['items']
                 if i['command'] == WAYPOINT]
    assert not any(math.dist(p, TARGETS_PX[2]) < 0.05 for p in positions)
    flight.vehicle.wait_for('current', where=lambda e: e['seq'] == 1)


def vlpa(flight, *args):
    return subprocess.run([sys.executable, '-m', 'vlpa_bringup.cli', 'replan', '--namespace',
                           flight.namespace, *args], capture_output=True, text=True, timeout=120)


def test_the_replan_command_takes_the_flying_mission_and_says_what_it_did(flight):
    survey = mission_name('command')
    flight.fly(survey)
    flight.set_confirm(True)
    lat, lon = latlon((350.0, 470.0))
    run = vlpa(flight, '--circle', f'{lat},{lon},20')
    assert run.returncode == 0, run.stdout + run.stderr + flight.log()
    assert f'mission {survey} re-planned as' in run.stdout and \
        'written, not uploaded' in run.stdout, run.stdout
    flight.set_confirm(False)
    before = missions_taken(flight.vehicle)
    run = vlpa(flight, '--drop', '1')   # the vehicle still flies `survey`
    assert run.returncode == 0, run.stdout + run.stderr + flight.log()
    assert f'mission {survey} re-planned as' in run.stdout and \
        'targets [0] done, targets [2, 3] from the vehicle' in run.stdout and \
        'goes on at row 2' in run.stdout, run.stdout
    new_mission_event(flight.vehicle, before)
    bad = vlpa(flight, '--polygon', f'{lat},{lon} {lat},{lon}')
    assert bad.returncode == 1 and 'INVALID_INPUT' in bad.stderr and '2 vertices' in bad.stderr
    unreadable = vlpa(flight, '--circle', 'north')
    assert unreadable.returncode == 2 and 'LAT,LON,RADIUS_M' in unreadable.stderr
