"""A `vlpa up` graph in its own processes, and a client that plans through it over real DDS."""
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from types import SimpleNamespace

import cv2
import rclpy
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import GeoReference

from vlpa_bringup.plan_client import send_goal
from vlpa_perception.synthetic import make_tile
from vlpa_planning.ros_common import PROGRESS

PAPER_INSTRUCTION = ('Create a flight plan for the quadcopter to fly around each building at a '
                     'height of 100 m, return to home, and land at the take-off point. '
                     'Avoid lakes.')
BOUNDS = (42.8845, -85.4235, 42.8775, -85.4143)


def children(pid: int) -> dict[int, str]:
    out = subprocess.run(['pgrep', '-a', '-P', str(pid)], capture_output=True, text=True).stdout
    return {int(line.split()[0]): line for line in out.splitlines()}


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f'/proc/{pid}/stat') as f:
        return f.read().split()[2] != 'Z'


@contextlib.contextmanager
def running_graph(folder, *up_args):
    """(namespace, client node, `vlpa up` process, its log) until the block ends."""
    namespace = f'/vlpa_t{uuid.uuid4().hex[:6]}'
    log = folder / 'up.log'
    with open(log, 'w') as out:
        up = subprocess.Popen([sys.executable, '-m', 'vlpa_bringup.cli', 'up',
                               '--namespace', namespace, *up_args],
                              stdout=out, stderr=subprocess.STDOUT)
    try:
        wait_for_log(up, log, 'vlpa up: ready', 120)
        rclpy.init()
        node = rclpy.create_node('graph_test_client', namespace=namespace)
        try:
            yield namespace, node, up, log
        finally:
            node.destroy_node()
            rclpy.shutdown()
    finally:
        if up.poll() is None:
            up.send_signal(signal.SIGTERM)
            up.wait(timeout=15)


def wait_for_log(up, log, text: str, timeout_s: float, count: int = 1) -> None:
    """Until `text` appears `count` times in the graph's log (its nodes log there too)."""
    deadline = time.monotonic() + timeout_s
    while log.read_text().count(text) < count:
        assert up.poll() is None, f'vlpa up exited:\n{log.read_text()}'
        assert time.monotonic() < deadline, f'{text!r} not logged:\n{log.read_text()}'
        time.sleep(0.2)


def call(node, client, request, timeout=30.0):
    assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not served'
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    assert future.done(), f'{client.srv_name}: no answer within {timeout} s'
    return future.result()


@contextlib.contextmanager
def spinning(node):
    """A SingleThreadedExecutor on `node` until the block ends, then shut down: a suspended
    wait holds the handles of what it waits on, so without it what the block destroyed would
    be destroyed whenever the garbage collector reached the executor (see RosSession.__exit__)."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        yield executor
    finally:
        executor.shutdown()


def plan(node, goal, timeout=120.0, also=None):
    """The goal through the CLI's own client code (it survives a lost acceptance): its result
    and feedback; `also` is called with each feedback as it comes."""
    client = ActionClient(node, PlanMission, 'plan_mission', feedback_sub_qos_profile=PROGRESS)
    assert client.wait_for_server(timeout_sec=30.0)
    feedback = []

    def on_feedback(msg):
        feedback.append(msg.feedback)
        if also is not None:
            also(msg.feedback)
    try:
        with spinning(node) as executor:
            result = send_goal(SimpleNamespace(executor=executor), client, goal,
                               threading.Event(), timeout, on_feedback=on_feedback)
    finally:
        client.destroy()
    return result, feedback


def goal_for(folder, instruction=PAPER_INSTRUCTION, seed=3, out='out'):
    image, _truth = make_tile(seed=seed, size=384)
    path = folder / f'tile{seed}.png'
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    nw_lat, nw_lon, se_lat, se_lon = BOUNDS
    return PlanMission.Goal(
        instruction=instruction, image_path=str(path), output_dir=str(folder / out),
        georef=GeoReference(nw_lat=nw_lat, nw_lon=nw_lon, se_lat=se_lat, se_lon=se_lon,
                            width_px=image.shape[1], height_px=image.shape[0]))
