"""The TSP and A* nodes in their own processes over real DDS.

Scene in (latched) -> route/ordered, route/refined, path and grid out (latched, seen by late
joiners); failures arrive as routes with their code and the nodes keep serving; nav_msgs/GetPlan
`plan_path` answers from this process.
"""
import copy
import math
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip('vlpa_interfaces.msg', reason='the workspace is not built and sourced '
                    '(./setup.sh; source install/setup.bash)')

import rclpy  # noqa: E402
from geometry_msgs.msg import Point32, Polygon, PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path as PathMsg  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402
from scipy.ndimage import binary_erosion  # noqa: E402
from sensor_msgs.msg import NavSatFix  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402
from vlpa_interfaces.msg import (ErrorCode, MissionOptions, PointedObject, Route,  # noqa: E402
                                 Scene)
from vlpa_interfaces.srv import OrderWaypoints  # noqa: E402

from vlpa_bridge.builder import MissionOptions as BuildOptions, build_mission  # noqa: E402
from vlpa_bridge.mission import MAV_CMD_NAV_LAND  # noqa: E402
from vlpa_perception.synthetic import make_tile  # noqa: E402
from vlpa_planning.conversions import (frame_from_msg, georef_to_msg, obstacle_grid,  # noqa: E402
                                       path_to_latlon, path_to_pixels)
from vlpa_planning.geo import GeoReference, LocalFrame  # noqa: E402
from vlpa_planning.planner import warm_up  # noqa: E402
from vlpa_planning.ros_common import LATCHED  # noqa: E402

SRC = Path(__file__).resolve().parents[2] / 'src'
GEOREF = GeoReference(42.8845, -85.4235, 42.8775, -85.4143, 512, 512)
HOME = (51.2, 51.2)
BLOCK = [(150, 150), (350, 150), (350, 350), (150, 350)]      # between home and the targets
TARGETS = [(400, 400), (300, 460), (460, 300), (250, 470), (470, 250)]  # behind BLOCK
POCKET = (450.0, 450.0)                                         # walled in: unreachable
WALLS = [[(420, 420), (480, 420), (480, 430), (420, 430)],
         [(420, 470), (480, 470), (480, 480), (420, 480)],
         [(420, 420), (430, 420), (430, 480), (420, 480)],
         [(470, 420), (480, 420), (480, 480), (470, 480)]]
TIMEOUT_S = 20.0
STARTUP_S = 120.0


def _start(module: str, namespace: str, log: Path, params=()) -> subprocess.Popen:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(SRC / 'vlpa_planning')] + ([env['PYTHONPATH']] if env.get('PYTHONPATH') else []))
    args = [a for param in params for a in ('-p', param)]
    with open(log, 'w') as out:
        return subprocess.Popen([sys.executable, '-m', module, '--ros-args', '-r',
                                 f'__ns:={namespace}', *args], stdout=out,
                                stderr=subprocess.STDOUT, env=env)


def _stop(procs: dict) -> None:
    """SIGINT every node still running, then wait for each (killed after 10 s)."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs.values():
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _wait_ready(node, procs: dict, logs: Path) -> None:
    """Until both nodes serve (they create their services after warming up): a scene
    published before a node started would be latched history, which it works on only for
    missions in flight (and no mission node runs here)."""
    clients = [node.create_client(OrderWaypoints, 'order_waypoints'),
               node.create_client(GetPlan, 'plan_path')]
    deadline = time.monotonic() + STARTUP_S
    while not all(client.service_is_ready() for client in clients):
        for name, proc in procs.items():
            assert proc.poll() is None, \
                f'{name} node exited:\n{(logs / f"{name}.log").read_text()}'
        assert time.monotonic() < deadline, f'planning nodes not ready within {STARTUP_S} s'
        rclpy.spin_once(node, timeout_sec=0.2)
    for client in clients:
        node.destroy_client(client)


@pytest.fixture(scope='module')
def nodes(tmp_path_factory):
    warm_up()  # compiles the kernels into numba's cache once, if needed, for both nodes
    namespace = f'/plan_t{uuid.uuid4().hex[:8]}'
    logs = tmp_path_factory.mktemp('nodes')
    procs = {name: _start(f'vlpa_planning.{name}_node', namespace, logs / f'{name}.log')
             for name in ('tsp', 'astar')}
    rclpy.init()
    node = rclpy.create_node('planning_test_client', namespace=namespace)
    _wait_ready(node, procs, logs)
    scene_pub = node.create_publisher(Scene, 'scene', LATCHED)
    yield node, scene_pub, procs, logs
    node.destroy_node()
    rclpy.shutdown()
    _stop(procs)


def _polygon(points) -> Polygon:
    return Polygon(points=[Point32(x=float(x), y=float(y), z=0.0) for x, y in points])


def _object(label, x, y, region=()) -> PointedObject:
    lat, lon = GEOREF.pixel_to_latlon(x, y)
    return PointedObject(label=label, x=float(x), y=float(y), latitude=lat, longitude=lon,
                         score=1.0, region=_polygon(region))


def _scene(mission_id, targets, obstacles, home=HOME, options=None) -> Scene:
    lat, lon = GEOREF.pixel_to_latlon(*home)
    scene = Scene(mission_id=mission_id, georef=georef_to_msg(GEOREF),
                  home=NavSatFix(latitude=lat, longitude=lon, altitude=0.0),
                  targets=[_object('building', x, y) for x, y in targets],
                  obstacles=[_object('lake', *np.mean(region, axis=0), region)
                             for region in obstacles],
                  options=options or MissionOptions(altitude_m=100.0, return_home=True))
    scene.header.frame_id = 'map'
    scene.error = ErrorCode(code=ErrorCode.SUCCESS, name='SUCCESS')
    return scene


class _Inbox:
    """A transient_local subscription that keeps every message it receives."""

    def __init__(self, node, msg_type, topic):
        self.messages = []
        self._node = node
        self._sub = node.create_subscription(msg_type, topic, self.messages.append, LATCHED)

    def wait_for(self, accept, what: str):
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:
            for msg in self.messages:
                if accept(msg):
                    return msg
            rclpy.spin_once(self._node, timeout_sec=0.1)
        raise AssertionError(f'no {what} within {TIMEOUT_S} s')

    def close(self):
        self._node.destroy_subscription(self._sub)


def _route(node, topic, mission_id) -> Route:
    inbox = _Inbox(node, Route, topic)
    try:
        return inbox.wait_for(lambda m: m.mission_id == mission_id, f'{topic} for {mission_id}')
    finally:
        inbox.close()


def _enu(px) -> tuple[float, float]:
    return _enu_from(HOME, px)


def _enu_from(home_px, px) -> tuple[float, float]:
    return LocalFrame(*GEOREF.pixel_to_latlon(*home_px)).to_enu(*GEOREF.pixel_to_latlon(*px))


def _blocked_cells(grid: OccupancyGrid) -> np.ndarray:
    """Cells deep inside obstacles: occupied with all eight neighbours occupied. The published
    grid is resampled from the planning grid, so a path may graze its boundary cells."""
    occ = np.asarray(grid.data, dtype=np.int16).reshape(grid.info.height, grid.info.width)
    return binary_erosion(occ == 100, structure=np.ones((3, 3), bool))


def _hits(grid: OccupancyGrid, blocked: np.ndarray, a, b) -> bool:
    """True when the segment a-b (map metres) passes through a blocked cell (fine sampling)."""
    res, ox, oy = grid.info.resolution, grid.info.origin.position.x, grid.info.origin.position.y
    n = max(2, int(math.dist(a, b) / (0.1 * res)) + 1)
    for t in np.linspace(0.0, 1.0, n):
        x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        col, row = math.floor((x - ox) / res), math.floor((y - oy) / res)
        if 0 <= row < blocked.shape[0] and 0 <= col < blocked.shape[1] and blocked[row, col]:
            return True
    return False


def _xy(poses) -> list[tuple[float, float]]:
    return [(p.pose.position.x, p.pose.position.y) for p in poses]


def test_scene_in_latched_route_path_and_grid_out_for_late_joiners(nodes):
    node, scene_pub, _procs, _logs = nodes
    scene_pub.publish(_scene('good', TARGETS, [BLOCK]))
    _route(node, 'route/refined', 'good')  # the pipeline has run; everything below joins late

    ordered = _route(node, 'route/ordered', 'good')
    refined = _route(node, 'route/refined', 'good')
    paths, grids = _Inbox(node, PathMsg, 'path'), _Inbox(node, OccupancyGrid, 'grid')
    # this mission's (stamped as its route), not an earlier one still latched
    path = paths.wait_for(lambda m: m.header.stamp == refined.path.header.stamp, 'its path')
    grid = grids.wait_for(lambda m: m.header.stamp == refined.header.stamp, 'its grid')

    for route in (ordered, refined):
        assert route.error.code == ErrorCode.SUCCESS, route.error.message
        assert sorted(route.order) == list(range(len(TARGETS))) and route.closed
    assert list(refined.order) == list(ordered.order)
    assert path.header.frame_id == 'map' and grid.header.frame_id == 'map'
    assert _xy(path.poses) == _xy(refined.path.poses)
    pts = _xy(path.poses)
    assert pts[0] == pytest.approx((0.0, 0.0), abs=1e-6)
    assert pts[-1] == pytest.approx((0.0, 0.0), abs=1e-6)
    assert len(refined.target_pose_index) == len(TARGETS)
    assert list(refined.target_pose_index) == sorted(refined.target_pose_index)
    for k, i in enumerate(refined.order):
        assert pts[refined.target_pose_index[k]] == pytest.approx(_enu(TARGETS[i]), abs=1e-3)
    assert all(p.pose.position.z == 100.0 for p in path.poses)

    blocked = _blocked_cells(grid)
    stops = [(0.0, 0.0)] + [_enu(TARGETS[i]) for i in refined.order] + [(0.0, 0.0)]
    assert _hits(grid, blocked, stops[0], stops[1]), 'the first straight leg must be blocked'
    assert _hits(grid, blocked, stops[-2], stops[-1]), 'the last straight leg must be blocked'
    for a, b in zip(pts, pts[1:]):
        assert not _hits(grid, blocked, a, b), f'path segment {a} -> {b} crosses an obstacle'
    assert refined.length_m == pytest.approx(sum(refined.leg_lengths_m))
    assert refined.length_m > ordered.length_m
    paths.close()
    grids.close()


def test_rviz_markers_show_the_numbered_targets_obstacles_and_fence(nodes):
    node, scene_pub, _procs, _logs = nodes
    scene_pub.publish(_scene('marked', TARGETS, [BLOCK]))
    refined = _route(node, 'route/refined', 'marked')
    inbox = _Inbox(node, MarkerArray, 'markers')
    try:
        markers = inbox.wait_for(lambda m: len(m.markers) > 1 and m.markers[-1].header.stamp
                                 == refined.header.stamp, 'its markers').markers
    finally:
        inbox.close()
    assert markers[0].action == Marker.DELETEALL
    by_ns = {}
    for marker in markers[1:]:
        assert marker.header.frame_id == 'map'
        by_ns.setdefault(marker.ns, []).append(marker)
    assert len({(m.ns, m.id) for m in markers[1:]}) == len(markers) - 1, 'ids must be unique'
    spheres = [m for m in by_ns['targets'] if m.type == Marker.SPHERE]
    labels = [m.text for m in by_ns['targets'] if m.type == Marker.TEXT_VIEW_FACING]
    assert labels == [str(k) for k in range(1, len(TARGETS) + 1)]
    for k, sphere in enumerate(spheres):  # the k-th visited target, where the route flies it
        expected = _enu(TARGETS[refined.order[k]])
        assert (sphere.pose.position.x, sphere.pose.position.y) == pytest.approx(expected,
                                                                                 abs=1e-3)
    (outline,) = by_ns['obstacles']
    assert [c for p in outline.points for c in (p.x, p.y)] == pytest.approx(
        [c for p in BLOCK + BLOCK[:1] for c in _enu(p)], abs=1e-3)
    assert len(by_ns['fence']) == 1 and len(by_ns['fence'][0].points) == 5
    assert 'orbits' not in by_ns  # the scene flies over its targets


def test_failures_arrive_as_routes_and_the_nodes_keep_serving(nodes):
    node, scene_pub, procs, _logs = nodes
    around_home = [(20, 20), (90, 20), (90, 90), (20, 90)]
    scene_pub.publish(_scene('home_blocked', TARGETS, [around_home]))
    scene_pub.publish(_scene('walled_in', [TARGETS[0], POCKET], WALLS))
    scene_pub.publish(_scene('no_targets', [], [BLOCK]))

    home_blocked = _route(node, 'route/refined', 'home_blocked')
    assert home_blocked.error.code == ErrorCode.START_OCCUPIED
    assert home_blocked.error.name == 'START_OCCUPIED'
    walled_in = _route(node, 'route/refined', 'walled_in')
    assert walled_in.error.code == ErrorCode.NO_VALID_PATH
    assert '[1]' in walled_in.error.message, walled_in.error.message
    assert not walled_in.path.poses
    no_targets = _route(node, 'route/refined', 'no_targets')
    assert no_targets.error.code == ErrorCode.NO_VIAPOINTS_GIVEN

    scene_pub.publish(_scene('after_errors', TARGETS[:3], [BLOCK]))
    after = _route(node, 'route/refined', 'after_errors')
    assert after.error.code == ErrorCode.SUCCESS, after.error.message
    assert sorted(after.order) == [0, 1, 2]
    assert all(proc.poll() is None for proc in procs.values())


def _malformed_scenes():
    """Scenes a stranger could publish: every field the planning nodes read, broken."""
    nan, inf = float('nan'), float('inf')
    cases = {}
    s = cases['nan_target'] = _scene('nan_target', TARGETS[:2], [])
    s.targets[0].x = nan
    s = cases['inf_home'] = _scene('inf_home', TARGETS[:2], [])
    s.home.latitude = inf
    s = cases['zero_tile'] = _scene('zero_tile', TARGETS[:2], [])
    s.georef.width_px = 0
    s = cases['inverted_tile'] = _scene('inverted_tile', TARGETS[:2], [])
    s.georef.nw_lat, s.georef.se_lat = s.georef.se_lat, s.georef.nw_lat
    s = cases['nan_region'] = _scene('nan_region', TARGETS[:2], [BLOCK])
    s.obstacles[0].region.points[1].x = nan
    s = cases['huge_region'] = _scene('huge_region', TARGETS[:2], [BLOCK])
    s.obstacles[0].region = _polygon([(150 + (k % 200), 150 + (k // 200)) for k in range(40000)])
    s = cases['many_targets'] = _scene('many_targets', [(10.0 + k % 400, 480.0) for k in
                                                        range(800)], [])
    s = cases['nan_altitude'] = _scene('nan_altitude', TARGETS[:2], [])
    s.options.altitude_m = nan
    s = cases['wrong_frame'] = _scene('wrong_frame', TARGETS[:2], [])
    s.header.frame_id = 'earth'
    s = cases['far_outside'] = _scene('far_outside', [(1e12, -1e12)], [])
    return cases


def test_malformed_scenes_get_a_route_with_a_code_and_no_node_dies(nodes):
    node, scene_pub, procs, logs = nodes
    cases = _malformed_scenes()
    for scene in cases.values():
        scene_pub.publish(scene)
    for mission_id in cases:
        refined = _route(node, 'route/refined', mission_id)
        if refined.error.code != ErrorCode.SUCCESS:
            assert refined.error.code != ErrorCode.UNKNOWN, \
                f'{mission_id}: a bad input must get its own code: {refined.error.message}'
            assert refined.error.message
    assert all(proc.poll() is None for proc in procs.values()), \
        {name: (logs / f'{name}.log').read_text()[-2000:] for name in procs}
    scene_pub.publish(_scene('after_fuzz', TARGETS[:3], [BLOCK]))
    assert _route(node, 'route/refined', 'after_fuzz').error.code == ErrorCode.SUCCESS


def _pose(xy) -> PoseStamped:
    pose = PoseStamped()
    pose.header.frame_id = 'map'
    pose.pose.position.x, pose.pose.position.y = xy
    pose.pose.orientation.w = 1.0
    return pose


def test_get_plan_from_another_process(nodes):
    node, scene_pub, _procs, _logs = nodes
    scene_pub.publish(_scene('for_get_plan', TARGETS, [BLOCK]))
    refined = _route(node, 'route/refined', 'for_get_plan')
    grids = _Inbox(node, OccupancyGrid, 'grid')
    # this mission's grid (stamped as its route), not an earlier one still latched
    grid = grids.wait_for(lambda m: m.header.stamp == refined.header.stamp, 'its grid')
    grids.close()
    client = node.create_client(GetPlan, 'plan_path')
    assert client.wait_for_service(timeout_sec=TIMEOUT_S), 'plan_path not served'

    def plan(goal_px):
        request = GetPlan.Request(start=_pose((0.0, 0.0)), goal=_pose(_enu(goal_px)))
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=TIMEOUT_S)
        assert future.done(), 'plan_path: no answer'
        return future.result().plan

    answer = plan((400.0, 400.0))
    pts = _xy(answer.poses)
    assert answer.header.frame_id == 'map' and len(pts) >= 3
    assert pts[0] == pytest.approx((0.0, 0.0), abs=1e-3)
    assert pts[-1] == pytest.approx(_enu((400.0, 400.0)), abs=1e-3)
    blocked = _blocked_cells(grid)
    assert _hits(grid, blocked, pts[0], pts[-1])
    for a, b in zip(pts, pts[1:]):
        assert not _hits(grid, blocked, a, b)
    assert not plan((250.0, 250.0)).poses, 'a goal deep inside the obstacle must get no plan'
    node.destroy_client(client)


def test_orbits_crossing_an_obstacle_are_flown_smaller_and_named_in_warnings(nodes):
    node, scene_pub, _procs, _logs = nodes
    # About 1.5 m/px: target 0 is ~105 m from BLOCK's corner, the others 160 m and more.
    orbit = MissionOptions(altitude_m=100.0, return_home=True, fly_around=True,
                           orbit_radius_m=120.0, orbit_turns=1.0)
    scene_pub.publish(_scene('orbits', TARGETS, [BLOCK], options=orbit))
    scene_pub.publish(_scene('no_orbits', TARGETS, [BLOCK]))
    refined = _route(node, 'route/refined', 'orbits')
    plain = _route(node, 'route/refined', 'no_orbits')
    assert refined.error.code == ErrorCode.SUCCESS, refined.error.message
    orbit_warnings = [w for w in refined.warnings if 'orbit' in w]
    assert len(orbit_warnings) == 1 and orbit_warnings[0].startswith('target 0 '), \
        refined.warnings
    assert 'orbit would cross an obstacle or its safety margin: orbited at' in orbit_warnings[0]
    assert not [w for w in plain.warnings if 'orbit' in w] and not plain.orbit_radii_m
    assert refined.options.orbit_radius_m == 120.0
    radii = dict(zip(refined.order, refined.orbit_radii_m))
    # target 0 about 105 m from the block, whose 5 m margin counts: a smaller circle
    assert 10.0 <= radii[0] < 100.0 and f'orbited at {radii[0]:.1f} m' in orbit_warnings[0]
    assert all(radius == 120.0 for i, radius in radii.items() if i != 0)
    assert _xy(refined.path.poses) == _xy(plain.path.poses)


@pytest.fixture(scope='module')
def open_tour_nodes(nodes, tmp_path_factory):
    """A TSP node with `tour: open` and an A* node, in their own namespace."""
    node, _scene_pub, _procs, _logs = nodes
    namespace = f'/open_t{uuid.uuid4().hex[:8]}'
    logs = tmp_path_factory.mktemp('open_nodes')
    procs = {'tsp': _start('vlpa_planning.tsp_node', namespace, logs / 'tsp.log',
                           ['tour:=open']),
             'astar': _start('vlpa_planning.astar_node', namespace, logs / 'astar.log')}
    client = rclpy.create_node('open_tour_client', namespace=namespace)
    _wait_ready(client, procs, logs)
    scene_pub = client.create_publisher(Scene, 'scene', LATCHED)
    yield client, scene_pub, procs, logs
    client.destroy_node()
    _stop(procs)


def _crosses(mask: np.ndarray, a, b) -> bool:
    """True when the pixel segment a-b touches a set pixel of `mask` (0.25 px steps)."""
    n = int(math.dist(a, b) * 4) + 2
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    return bool(mask[np.round(ys).astype(int), np.round(xs).astype(int)].any())


@pytest.mark.parametrize('options', [MissionOptions(altitude_m=60.0, return_home=True),
                                     MissionOptions(altitude_m=60.0, land=True)],
                         ids=['return_home', 'land_implies_home'])
def test_open_tour_returning_home_flies_a_planned_return_leg_clear_of_the_lake(
        open_tour_nodes, options):
    """tour: open orders as an open path, but a mission that returns home (or lands, at home)
    gets the refined return leg: every flown segment of the built mission, return and landing
    included, stays out of the tile's ground-truth lake (make_tile, not the planner's grid)."""
    client, scene_pub, procs, logs = open_tour_nodes
    _image, truth = make_tile(3)
    lake = np.zeros((512, 512), np.uint8)
    for outline in truth.lakes:
        cv2.fillPoly(lake, [outline.reshape(-1, 1, 2)], 1)
    home = (340.0, 220.0)
    targets = [b.centre for b in truth.buildings if _crosses(lake, b.centre, home)]
    assert len(targets) >= 3, 'seed 3 has buildings across the lake from this home'
    mission_id = f'open_{uuid.uuid4().hex[:6]}'
    scene = _scene(mission_id, targets, [outline.tolist() for outline in truth.lakes],
                   home=home, options=options)
    scene_pub.publish(scene)
    try:
        refined = _route(client, 'route/refined', mission_id)
    except AssertionError:
        raise AssertionError(''.join((logs / f).read_text() for f in ('tsp.log', 'astar.log')))
    assert refined.error.code == ErrorCode.SUCCESS, refined.error.message
    assert refined.closed and len(refined.leg_lengths_m) == len(targets) + 1
    last = targets[refined.order[-1]]
    assert _crosses(lake, last, home), 'a straight return would cross the lake'

    home_latlon = GEOREF.pixel_to_latlon(*home)
    mission = build_mission(home_latlon, path_to_latlon(refined.path, home_latlon),
                            list(refined.target_pose_index),
                            BuildOptions(altitude_m=60.0, land=True))
    assert mission.items[-1].command == MAV_CMD_NAV_LAND
    flown = [home] + [GEOREF.latlon_to_pixel(i.lat, i.lon) for i in mission.items]
    assert flown[-1] == pytest.approx(home, abs=1e-3), 'the mission lands at home'
    for a, b in zip(flown, flown[1:]):
        assert not _crosses(lake, a, b), f'flown segment {a} -> {b} crosses the lake'


def test_a_home_off_the_tile_is_flown_from_with_the_grid_reaching_it(nodes):
    """Home 120 px (about 176 m) west of the tile: the grid reaches it, a warning says the
    legs there cross ground the image does not show, and the route still avoids the block."""
    node, scene_pub, _procs, _logs = nodes
    off = (-120.0, 250.0)
    scene_pub.publish(_scene('off_tile', TARGETS, [BLOCK], home=off))
    refined = _route(node, 'route/refined', 'off_tile')
    assert refined.error.code == ErrorCode.SUCCESS, refined.error.message
    [note] = [w for w in refined.warnings if 'off the image' in w]
    assert note.startswith('home is 17') and 'extended' in note
    grids = _Inbox(node, OccupancyGrid, 'grid')
    try:
        grid = grids.wait_for(lambda m: m.header.stamp == refined.header.stamp, 'its grid')
    finally:
        grids.close()
    origin, res = grid.info.origin.position, grid.info.resolution
    assert origin.x < 0.0 < origin.x + grid.info.width * res, 'the grid holds home'
    pts = _xy(refined.path.poses)
    assert pts[0] == pytest.approx((0.0, 0.0), abs=1e-6) and \
        pts[-1] == pytest.approx((0.0, 0.0), abs=1e-6)
    blocked = _blocked_cells(grid)
    assert blocked.any()
    for a, b in zip(pts, pts[1:]):
        assert not _hits(grid, blocked, a, b), f'path segment {a} -> {b} crosses an obstacle'
    for k, i in enumerate(refined.order):
        assert pts[refined.target_pose_index[k]] == pytest.approx(_enu_from(off, TARGETS[i]),
                                                                  abs=1e-3)


def _near(points_px, centre, radius) -> bool:
    """Whether the polyline passes within `radius` px of `centre` (fine sampling)."""
    for a, b in zip(points_px, points_px[1:]):
        for t in np.linspace(0.0, 1.0, 200):
            if math.dist((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])), centre) < radius:
                return True
    return False


def test_the_astar_node_refines_on_the_grid_the_ordered_route_carries(nodes):
    """route/ordered carries the tsp node's grid, cell for cell. A wall added to the carried
    grid only (no obstacle of the route has it) is flown around, so the astar node plans on
    it; carried with other grid parameters than its own, it is ignored and the leg is straight."""
    node, scene_pub, _procs, _logs = nodes
    scene = _scene('carried', TARGETS, [BLOCK])
    scene_pub.publish(scene)
    ordered = _route(node, 'route/ordered', 'carried')
    assert ordered.error.code == ErrorCode.SUCCESS, ordered.error.message
    built = obstacle_grid(scene, 5.0, 5.0, 28.0)   # the nodes' defaults
    carried = frame_from_msg(ordered.grid, GEOREF.metres_per_pixel())
    assert (carried.dx, carried.dy) == (0.0, 0.0)
    np.testing.assert_array_equal(carried.grid.occupied, built.occupied)

    a, b = (TARGETS[i] for i in ordered.order[:2])
    wall = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0)
    rows, cols = np.mgrid[:built.n_rows, :built.n_cols]
    walled = built.occupied | (np.hypot((cols + 0.5) * 5.0 - wall[0],
                                        (rows + 0.5) * 5.0 - wall[1]) < 15.0)
    home = (ordered.home.latitude, ordered.home.longitude)
    for mission_id, margin, avoided in (('carried_wall', 5.0, True),
                                        ('carried_other', 7.0, False)):
        msg = copy.deepcopy(ordered)
        msg.mission_id = mission_id
        msg.grid.occupied = np.packbits(walled, axis=None).tobytes()
        msg.grid.safety_margin_m = margin
        ordered_pub = node.create_publisher(Route, 'route/ordered', LATCHED)
        ordered_pub.publish(msg)
        refined = _route(node, 'route/refined', mission_id)
        node.destroy_publisher(ordered_pub)
        assert refined.error.code == ErrorCode.SUCCESS, refined.error.message
        path_px = path_to_pixels(refined.path, GEOREF, home)
        assert _near(path_px, wall, 10.0) != avoided, (mission_id, avoided)
