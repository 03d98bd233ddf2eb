"""plan_mission on its own: a stage that never answers times out, a goal can be canceled, a
client learns within seconds that the server died, a shutdown ends a running goal cleanly.

Only the mission node runs (its own process): no pointing node answers, so the goal waits in
the perception stage, which is what these cases need.
"""
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
import warnings
from types import SimpleNamespace

import pytest
import rclpy
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import NavSatFix, NavSatStatus
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import ErrorCode, MissionRequest

from graph_helpers import spinning
from vlpa_bringup import plan_client
from vlpa_bringup.graph import GraphError
from vlpa_bringup.plan_client import accepted_goal
from vlpa_planning.ros_common import LATCHED


@pytest.fixture
def mission_node(tmp_path, request):
    """Parameters beyond stage_timeout_s:=2.0 come from the test's `params` mark."""
    marker = request.node.get_closest_marker('params')
    params = ['stage_timeout_s:=2.0', *(marker.args if marker else ())]
    namespace = f'/vlpa_m{uuid.uuid4().hex[:6]}'
    log = tmp_path / 'mission_node.log'
    with open(log, 'w') as err:
        process = subprocess.Popen(
            [sys.executable, '-m', 'vlpa_bringup.mission_node', '--ros-args',
             '-r', f'__ns:={namespace}', *(a for p in params for a in ('-p', p))],
            stderr=err, env={**os.environ, 'PYTHONFAULTHANDLER': '1'})
    rclpy.init()
    node = rclpy.create_node('mission_test_client', namespace=namespace)
    client = ActionClient(node, PlanMission, 'plan_mission')
    assert client.wait_for_server(timeout_sec=30.0)
    yield node, client, process, log
    client.destroy()
    node.destroy_node()
    rclpy.shutdown()
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        # Seen once in a full run under load (exit normally takes 0.2-0.3 s), never when run
        # alone; the cause is not known. SIGABRT makes faulthandler print every thread's stack,
        # which the warning carries, so the hang can be found; the cases above it still count.
        process.send_signal(signal.SIGABRT)
        process.wait(timeout=10)
        warnings.warn(f'the mission node did not exit within 20 s of SIGINT; its stacks:\n'
                      f'{log.read_text()[-6000:]}')
    sys.stderr.write(log.read_text())  # shown with a failing case, as captured stderr


def _send_goal(node, client, goal, on_feedback=None):
    with spinning(node) as executor:
        return accepted_goal(executor, client, goal, on_feedback=on_feedback)


def _send(node, client, on_feedback=None):
    handle, _lost = _send_goal(node, client, PlanMission.Goal(instruction='fly over every barn'),
                               on_feedback)
    return handle


def _when_logged(log, text, then):
    """Run `then` in a thread once the node has logged `text`."""
    def watch():
        deadline = time.monotonic() + 30
        while text not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        then()
    thread = threading.Thread(target=watch)
    thread.start()
    return thread


def test_a_silent_stage_times_out_with_its_name_and_heartbeats_meanwhile(mission_node):
    node, client, _process, _log = mission_node
    feedback = []
    handle = _send(node, client, on_feedback=lambda m: feedback.append(m.feedback))
    started = time.monotonic()
    future = handle.get_result_async()
    rclpy.spin_until_future_complete(node, future, timeout_sec=15.0)
    response = future.result()
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error.code == ErrorCode.TIMEOUT
    assert response.result.failed_stage == 'perception'
    assert 1.5 < time.monotonic() - started < 10.0
    assert 'stage_timeout_s' in response.result.error.message
    beats = [f for f in feedback if f.heartbeat]
    assert beats and {f.stage for f in beats} == {'perception'}


@pytest.mark.params('mission_timeout_s:=1.0')
def test_the_whole_mission_deadline_cuts_a_stage_short_and_says_so(mission_node):
    node, client, _process, _log = mission_node
    handle = _send(node, client)
    started = time.monotonic()
    future = handle.get_result_async()
    rclpy.spin_until_future_complete(node, future, timeout_sec=15.0)
    result = future.result().result
    assert result.error.code == ErrorCode.TIMEOUT and result.failed_stage == 'perception'
    assert 'mission_timeout_s' in result.error.message
    assert time.monotonic() - started < 1.9  # before the 2 s stage timeout


def test_home_from_the_robots_gps_topic_reaches_the_mission_request(mission_node):
    node, client, _process, _log = mission_node
    fix = NavSatFix(latitude=42.8801, longitude=-85.4102, altitude=240.0)
    fix.status.status = NavSatStatus.STATUS_FIX
    gps = node.create_publisher(NavSatFix, 'home_fix', qos_profile_sensor_data)
    requests = []
    node.create_subscription(MissionRequest, 'mission_request', requests.append, LATCHED)
    # A GPS driver publishes best effort at a steady rate, so does this one, for the whole case:
    # the publisher seeing the subscription does not mean the node has matched the publisher
    # yet (a CI run under load lost all of five fixes sent at once).
    node.create_timer(0.1, lambda: gps.publish(fix))
    with spinning(node) as executor:
        deadline = time.monotonic() + 10
        while not gps.get_subscription_count() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        until = time.monotonic() + 2.0
        while time.monotonic() < until:
            executor.spin_once(timeout_sec=0.1)
        handle, _ = accepted_goal(executor, client, PlanMission.Goal(
            instruction='fly over every barn', home_source='topic'))
        deadline = time.monotonic() + 10
        while not requests and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    (request,) = requests
    assert request.has_home and (request.home_lat, request.home_lon) == (42.8801, -85.4102)
    assert not request.has_home_alt
    cancel = handle.cancel_goal_async()
    rclpy.spin_until_future_complete(node, cancel, timeout_sec=10.0)


def test_home_from_a_vehicle_that_never_sent_one_is_not_ready(mission_node):
    node, client, _process, _log = mission_node
    handle, _ = _send_goal(node, client, PlanMission.Goal(instruction='fly over every barn',
                                                          home_source='vehicle'))
    future = handle.get_result_async()
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    result = future.result().result
    assert result.error.code == ErrorCode.NOT_READY and 'no home from the vehicle' in \
        result.error.message


def test_a_client_learns_within_seconds_that_the_server_died(mission_node, monkeypatch):
    node, client, process, log = mission_node
    monkeypatch.setattr(plan_client, 'SILENCE_S', 3.0)
    killer = _when_logged(log, ': planning "', process.kill)
    started = time.monotonic()
    try:
        with spinning(node) as executor, pytest.raises(GraphError, match='went silent'):
            plan_client.send_goal(SimpleNamespace(executor=executor), client,
                                  PlanMission.Goal(instruction='fly over every barn'),
                                  threading.Event(), 60.0)
    finally:
        killer.join()
    assert time.monotonic() - started < 10.0


def test_a_shutdown_during_a_goal_aborts_it_cleanly(mission_node):
    node, client, process, log = mission_node
    handle = _send(node, client)
    result = handle.get_result_async()
    rclpy.spin_until_future_complete(node, result, timeout_sec=0.5)  # the request goes out
    process.send_signal(signal.SIGINT)
    rclpy.spin_until_future_complete(node, result, timeout_sec=10.0)
    assert result.done(), 'the goal got no result before the node stopped'
    assert result.result().status == GoalStatus.STATUS_ABORTED
    assert 'shutting down' in result.result().result.error.message
    assert process.wait(timeout=20) == 0
    text = log.read_text()
    assert 'Traceback' not in text and 'RCLError' not in text, text


@pytest.mark.params('max_missions:=1', 'queue_limit:=1')
def test_goals_beyond_max_missions_wait_in_a_queue_and_past_it_are_told_why(mission_node):
    node, client, _process, _log = mission_node
    feedback = {'first': [], 'second': []}
    first = _send(node, client, on_feedback=lambda m: feedback['first'].append(m.feedback))
    second = _send(node, client, on_feedback=lambda m: feedback['second'].append(m.feedback))
    third = _send(node, client)
    results = [h.get_result_async() for h in (first, second, third)]
    done_at = {}
    deadline = time.monotonic() + 20
    while len(done_at) < 3 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        for k, future in enumerate(results):
            if future.done() and k not in done_at:
                done_at[k] = time.monotonic()
    assert len(done_at) == 3, 'not every goal ended'
    full = results[2].result()
    assert full.status == GoalStatus.STATUS_ABORTED
    assert full.result.error.code == ErrorCode.NOT_READY
    assert 'queue is full' in full.result.error.message
    for future in results[:2]:  # each waited for its own stage and timed out there
        assert future.result().result.error.code == ErrorCode.TIMEOUT
    assert done_at[2] < done_at[0] < done_at[1], 'the queued goal ran before the first ended'
    queued = [f for f in feedback['second'] if f.stage == 'queued']
    assert queued and 'queued: 1 of 1 waiting, 1 missions running' in queued[0].message
    assert not any(f.stage == 'queued' for f in feedback['first'])


@pytest.mark.params('max_missions:=1')
def test_a_queued_goal_can_be_canceled_before_it_runs(mission_node):
    node, client, _process, _log = mission_node
    first, second = _send(node, client), _send(node, client)
    cancel = second.cancel_goal_async()
    rclpy.spin_until_future_complete(node, cancel, timeout_sec=10.0)
    future = second.get_result_async()
    rclpy.spin_until_future_complete(node, future, timeout_sec=1.5)  # before the first ends
    assert future.done(), 'the canceled goal waited for a slot'
    assert future.result().status == GoalStatus.STATUS_CANCELED
    assert future.result().result.error.message == 'canceled while queued'
    rest = first.get_result_async()
    rclpy.spin_until_future_complete(node, rest, timeout_sec=10.0)
    assert rest.result().result.error.code == ErrorCode.TIMEOUT


def test_a_goal_can_be_canceled(mission_node):
    node, client, _process, _log = mission_node
    handle = _send(node, client)
    cancel = handle.cancel_goal_async()
    rclpy.spin_until_future_complete(node, cancel, timeout_sec=10.0)
    assert len(cancel.result().goals_canceling) == 1
    future = handle.get_result_async()
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    response = future.result()
    assert response.status == GoalStatus.STATUS_CANCELED
    assert response.result.error.code == ErrorCode.CANCELED


class _LostAcceptance(ActionClient):
    """Sends the goal for real but never sees its acceptance: what a DDS race does when the
    server has not yet discovered where to answer (it cannot be provoked on demand, so it is
    imitated here, on the client side only)."""

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        super().send_goal_async(goal, feedback_callback, goal_uuid)
        return Future()


def test_a_lost_acceptance_still_gets_the_result(mission_node, monkeypatch):
    node, _client, _process, _log = mission_node
    monkeypatch.setattr(plan_client, 'ACCEPTANCE_S', 1.0)
    notes = []
    with spinning(node) as executor:
        client = _LostAcceptance(node, PlanMission, 'plan_mission')
        try:
            assert client.wait_for_server(timeout_sec=30.0)
            result = plan_client.send_goal(SimpleNamespace(executor=executor), client,
                                           PlanMission.Goal(instruction='fly over every barn'),
                                           threading.Event(), 30.0, say=notes.append)
        finally:
            client.destroy()
    assert notes and 'by its id' in notes[0]
    assert result.error.code == ErrorCode.TIMEOUT and result.failed_stage == 'perception'
