"""The graph as users run it: `vlpa up` starts every node in its own process over real DDS.

A client in this (separate) process discovers the nodes, calls a service, runs plan_mission to a
result with a nav_msgs/Path; supervision restarts a killed node; SIGTERM leaves no process.
"""
import json
import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
import rclpy
from rclpy.node import NodeNameNonExistentError
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import ErrorCode
from vlpa_interfaces.srv import ParseInstruction

from graph_helpers import (PAPER_INSTRUCTION, alive, call, children, goal_for, plan,
                           running_graph, wait_for_log)
from raster_helpers import UTM16N, pyproj_latlon, write_geotiff
from vlpa_bringup.graph import NODES
from vlpa_perception.synthetic import make_tile
from vlpa_planning.conversions import path_to_latlon


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    with running_graph(tmp_path_factory.mktemp('graph')) as running:
        yield running


def test_every_node_is_discoverable_from_another_process(graph):
    namespace, node, _up, _log = graph
    deadline = time.monotonic() + 10
    expected = {f'{namespace}/{spec.name}' for spec in NODES}
    seen = set()
    while time.monotonic() < deadline and not expected <= seen:
        rclpy.spin_once(node, timeout_sec=0.2)
        seen = {f'{ns}/{name}' for name, ns in node.get_node_names_and_namespaces()}
    assert expected <= seen


def test_each_node_publishes_exactly_its_declared_topics(graph):
    """The declared topics are what a recording waits for: one missing would go unrecorded."""
    namespace, node, _up, _log = graph
    declared = {spec.name: {f'{namespace}/{t}' for t in spec.publishes} for spec in NODES}
    deadline = time.monotonic() + 10
    while True:
        rclpy.spin_once(node, timeout_sec=0.2)
        try:
            published = {spec.name: {
                topic for topic, _ in node.get_publisher_names_and_types_by_node(
                    spec.name, namespace) if topic.startswith(namespace + '/')
                and '/_' not in topic} for spec in NODES}
        except NodeNameNonExistentError:
            published = None  # not discovered yet by this client
        if published == declared or time.monotonic() > deadline:
            break
    assert published == declared


def test_parse_instruction_service_answers_over_dds(graph):
    _ns, node, _up, _log = graph
    client = node.create_client(ParseInstruction, 'parse_instruction')
    response = call(node, client, ParseInstruction.Request(instruction=PAPER_INSTRUCTION))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    assert response.targets == ['building'] and response.obstacles == ['water']
    assert response.options.altitude_m == pytest.approx(100.0)
    assert response.options.return_home and response.options.land
    bad = call(node, client, ParseInstruction.Request(instruction='hello there'))
    assert bad.error.code == ErrorCode.INSTRUCTION_NOT_UNDERSTOOD


def test_plan_mission_gives_feedback_and_a_path(graph, tmp_path):
    _ns, node, _up, _log = graph
    result, feedback = plan(node, goal_for(tmp_path))
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    # feedback is a topic: in order, but under load one message can be missed (seen here)
    stages = {'perception', 'ordering', 'refinement', 'mission', 'done'}
    assert feedback and {f.stage for f in feedback} <= stages
    assert all(b.progress >= a.progress for a, b in zip(feedback, feedback[1:]))
    path = result.route.path
    assert path.header.frame_id == 'map' and len(path.poses) >= 2
    assert len(result.route.order) == len(result.route.targets) > 0
    assert any(f.endswith('mission.plan') for f in result.output_files)


def test_a_bad_goal_returns_its_code_and_the_graph_keeps_serving(graph, tmp_path):
    _ns, node, _up, _log = graph
    goal = goal_for(tmp_path)
    goal.image_path = str(tmp_path / 'missing.png')
    result, _ = plan(node, goal)
    assert result.error.code == ErrorCode.BAD_IMAGE and result.failed_stage == 'perception'
    result, _ = plan(node, goal_for(tmp_path, instruction='Survey the area please.'))
    assert result.error.code == ErrorCode.INSTRUCTION_NOT_UNDERSTOOD
    result, _ = plan(node, goal_for(tmp_path))
    assert result.error.code == ErrorCode.SUCCESS


def test_plan_mission_from_a_geotiff_with_no_georef(graph, tmp_path):
    """A GeoTIFF in UTM 16N and an empty georef field: the file's reference goes down the whole
    pipeline. Targets' lat/lon are pyproj's conversion of their pixels, and so are the mission
    file's items and the path at each target."""
    _ns, node, _up, _log = graph
    image, _truth = make_tile(seed=3, size=384)
    transform = write_geotiff(tmp_path / 'area.tif', image, UTM16N)
    goal = PlanMission.Goal(instruction=PAPER_INSTRUCTION, image_path=str(tmp_path / 'area.tif'),
                            output_dir=str(tmp_path / 'out'))
    result, _ = plan(node, goal)
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    route = result.route
    assert route.georef.crs == UTM16N and route.georef.transform.tolist() == list(transform)
    lat, lon = pyproj_latlon(UTM16N, transform, [t.x for t in route.targets],
                             [t.y for t in route.targets])
    targets = np.array([(t.latitude, t.longitude) for t in route.targets])
    assert targets == pytest.approx(np.column_stack([lat, lon]), abs=1e-11)
    path = np.array(path_to_latlon(route.path, (route.home.latitude, route.home.longitude)))
    visited = targets[list(route.order)]
    assert path[list(route.target_pose_index)] == pytest.approx(visited, abs=1e-8)
    plan_file = next(f for f in result.output_files if f.endswith('mission.plan'))
    items = [i['params'][4:6] for i in json.load(open(plan_file))['mission']['items']]
    for lat_lon in visited:
        assert any(item == pytest.approx(lat_lon, abs=1e-7) for item in items), lat_lon
    assert os.path.getsize(os.path.join(os.path.dirname(plan_file), 'route.png')) > 10_000


def test_a_nonsense_option_fails_the_mission_and_no_node_dies(graph, tmp_path):
    _ns, node, up, log = graph
    before = set(children(up.pid))
    goal = goal_for(tmp_path)
    goal.override_options = True
    goal.options.altitude_m = 100.0
    goal.options.fly_around = True
    goal.options.orbit_radius_m = float('inf')
    goal.options.orbit_turns = 1.0
    result, _ = plan(node, goal)
    assert result.error.code != ErrorCode.SUCCESS, 'an infinite orbit radius was accepted'
    assert result.error.message
    result, _ = plan(node, goal_for(tmp_path))
    assert result.error.code == ErrorCode.SUCCESS
    assert set(children(up.pid)) == before, f'a node was restarted:\n{log.read_text()}'


def test_a_goal_naming_a_folder_outside_the_output_roots_is_refused(graph, tmp_path):
    _ns, node, _up, _log = graph
    goal = goal_for(tmp_path)
    goal.output_dir = os.path.join(os.path.expanduser('~'), f'vlpa-refused-{os.getpid()}')
    result, _ = plan(node, goal)
    assert result.error.code == ErrorCode.INVALID_INPUT and result.failed_stage == 'mission'
    assert 'outside the allowed output roots' in result.error.message
    assert not os.path.exists(goal.output_dir)


def test_a_killed_node_is_restarted_and_serves_again(graph):
    _ns, node, up, log = graph
    pointing = [pid for pid, cmd in children(up.pid).items() if 'pointing_node' in cmd]
    assert len(pointing) == 1
    os.kill(pointing[0], signal.SIGKILL)
    started = time.monotonic()
    client = node.create_client(ParseInstruction, 'parse_instruction')
    deadline = started + 15
    while True:
        restarted = [pid for pid, cmd in children(up.pid).items()
                     if 'pointing_node' in cmd and pid != pointing[0]]
        if restarted and client.wait_for_service(timeout_sec=0.5):
            future = client.call_async(ParseInstruction.Request(instruction=PAPER_INSTRUCTION))
            rclpy.spin_until_future_complete(node, future, timeout_sec=5)
            if future.done() and future.result().error.code == ErrorCode.SUCCESS:
                break
        assert time.monotonic() < deadline, f'pointing not back in 15 s:\n{log.read_text()}'
    assert 'exited with code -9' in log.read_text()


def test_sigterm_stops_everything_within_10_s(tmp_path):
    """Every node stops on the supervisor's SIGINT, none needs a SIGTERM or SIGKILL. A graph of
    its own: the module's serves the other tests, in whatever order they run."""
    log = tmp_path / 'up.log'
    with open(log, 'w') as out:
        up = subprocess.Popen([sys.executable, '-m', 'vlpa_bringup.cli', 'up', '--namespace',
                               f'/vlpa_t{uuid.uuid4().hex[:6]}'],
                              stdout=out, stderr=subprocess.STDOUT)
    try:
        wait_for_log(up, log, 'vlpa up: ready', 120)
    except BaseException:
        up.kill()
        raise
    pids = list(children(up.pid))
    assert len(pids) == len(NODES)
    up.send_signal(signal.SIGTERM)
    up.wait(timeout=10)
    deadline = time.monotonic() + 10
    while any(alive(pid) for pid in pids):
        assert time.monotonic() < deadline, 'nodes left behind'
        time.sleep(0.1)
    assert up.returncode == 0, log.read_text()
    assert 'did not stop' not in log.read_text(), log.read_text()
