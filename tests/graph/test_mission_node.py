"""plan_mission on its own: a stage that never answers times out, a goal can be canceled.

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
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import ErrorCode

from vlpa_bringup import plan_client
from vlpa_bringup.plan_client import accepted_goal


@pytest.fixture
def mission_node(tmp_path):
    namespace = f'/vlpa_m{uuid.uuid4().hex[:6]}'
    log = tmp_path / 'mission_node.log'
    with open(log, 'w') as err:
        process = subprocess.Popen(
            [sys.executable, '-m', 'vlpa_bringup.mission_node', '--ros-args',
             '-r', f'__ns:={namespace}', '-p', 'stage_timeout_s:=2.0'],
            stderr=err, env={**os.environ, 'PYTHONFAULTHANDLER': '1'})
    rclpy.init()
    node = rclpy.create_node('mission_test_client', namespace=namespace)
    client = ActionClient(node, PlanMission, 'plan_mission')
    assert client.wait_for_server(timeout_sec=30.0)
    yield node, client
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


def _send(node, client):
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        handle, _lost = accepted_goal(executor, client,
                                      PlanMission.Goal(instruction='fly over every barn'))
    finally:
        executor.remove_node(node)
    return handle


def test_a_silent_stage_times_out_with_its_name(mission_node):
    node, client = mission_node
    handle = _send(node, client)
    started = time.monotonic()
    future = handle.get_result_async()
    rclpy.spin_until_future_complete(node, future, timeout_sec=15.0)
    response = future.result()
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error.code == ErrorCode.TIMEOUT
    assert response.result.failed_stage == 'perception'
    assert 1.5 < time.monotonic() - started < 10.0


def test_a_goal_can_be_canceled(mission_node):
    node, client = mission_node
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
    node, _client = mission_node
    monkeypatch.setattr(plan_client, 'ACCEPTANCE_S', 1.0)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = _LostAcceptance(node, PlanMission, 'plan_mission')
    notes = []
    try:
        assert client.wait_for_server(timeout_sec=30.0)
        result = plan_client.send_goal(SimpleNamespace(executor=executor), client,
                                       PlanMission.Goal(instruction='fly over every barn'),
                                       threading.Event(), 30.0, say=notes.append)
    finally:
        client.destroy()
        executor.remove_node(node)
    assert notes and 'by its id' in notes[0]
    assert result.error.code == ErrorCode.TIMEOUT and result.failed_stage == 'perception'
