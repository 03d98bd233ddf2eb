"""A stage that stalls (SIGSTOP: alive, on the graph, answering nothing) ends the goal with
TIMEOUT naming the stage within stage_timeout_s; when it wakes it does not work on the mission
that timed out, nothing is written for it, and the next mission succeeds. A stage that tells
its progress is not stalled."""
import os
import signal
import threading
import time

import pytest
from vlpa_interfaces.msg import ErrorCode, MissionRequest, Route, StageProgress
from vlpa_planning.ros_common import LATCHED

from graph_helpers import children, goal_for, plan, running_graph, wait_for_log

STAGE_TIMEOUT_S = 8.0
PACKAGED = os.path.join(os.path.dirname(__file__), '..', '..', 'src', 'vlpa_bringup', 'config',
                        'vlpa.yaml')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    folder = tmp_path_factory.mktemp('stall')
    with open(PACKAGED) as packaged:
        text = packaged.read()
    assert 'stage_timeout_s: 180.0' in text
    params = folder / 'vlpa.yaml'
    params.write_text(text.replace('stage_timeout_s: 180.0',
                                   f'stage_timeout_s: {STAGE_TIMEOUT_S}'))
    with running_graph(folder, '--params', str(params)) as running:
        yield running


def test_a_stalled_astar_is_a_timeout_of_refinement_and_its_mission_stays_unplanned(graph,
                                                                                    tmp_path):
    _ns, node, up, log = graph
    astar = next(pid for pid, cmd in children(up.pid).items() if '.astar_node' in cmd)
    os.kill(astar, signal.SIGSTOP)
    try:
        started = time.monotonic()
        stalled, _ = plan(node, goal_for(tmp_path, out='stalled'))
        waited = time.monotonic() - started
    finally:
        os.kill(astar, signal.SIGCONT)
    assert stalled.error.code == ErrorCode.TIMEOUT, stalled.error.message
    assert stalled.failed_stage == 'refinement', stalled.failed_stage
    assert waited < STAGE_TIMEOUT_S + 20.0
    # awake, astar sees the mission is no longer in flight
    wait_for_log(up, log, f'mission {stalled.mission_id}: not worked on', 30)
    again, _ = plan(node, goal_for(tmp_path, out='again'))
    assert again.error.code == ErrorCode.SUCCESS, f'{again.failed_stage}: {again.error}'
    assert not (tmp_path / 'stalled' / 'mission.plan').exists()
    assert (tmp_path / 'again' / 'mission.plan').is_file()


def test_a_late_route_of_a_timed_out_mission_is_never_written(graph, tmp_path):
    """What a stage that woke with a stale mission/active publishes (it took its input before
    the newer mission/active; seen once in CI): the route of the mission that timed out, newer
    than every mission/active. The mission node names the mission abandoned, so the bridge
    skips the route at once instead of taking it for one published by hand."""
    _ns, node, up, log = graph
    planned, _ = plan(node, goal_for(tmp_path, out='planned'))
    assert planned.error.code == ErrorCode.SUCCESS, f'{planned.failed_stage}: {planned.error}'
    astar = next(pid for pid, cmd in children(up.pid).items() if '.astar_node' in cmd)
    os.kill(astar, signal.SIGSTOP)
    try:
        stalled, _ = plan(node, goal_for(tmp_path, out='stalled'))
        assert stalled.error.code == ErrorCode.TIMEOUT, stalled.error.message
        late = node.create_publisher(Route, 'route/refined', LATCHED)
        late.publish(replace_fields(planned.route, mission_id=stalled.mission_id,
                                    output_dir=str(tmp_path / 'late')))
        wait_for_log(up, log, f'mission {stalled.mission_id}: not worked on: the mission '
                     'ended unfinished', 10)
    finally:
        os.kill(astar, signal.SIGCONT)
    time.sleep(3.0)  # past the bridge's grace for a route no mission claims
    assert not (tmp_path / 'late').exists()
    assert not (tmp_path / 'stalled' / 'mission.plan').exists()
    node.destroy_publisher(late)


def test_a_stalled_bridge_writes_nothing_for_the_mission_that_timed_out(graph, tmp_path):
    """Woken past the timeout, the bridge holds the mission's route and the mission/active that
    ended the mission; it writes nothing, whichever it takes first (the order varies from run
    to run: test_inflight covers the route first, which settles before it runs)."""
    _ns, node, up, log = graph
    bridge = next(pid for pid, cmd in children(up.pid).items() if '.bridge_node' in cmd)
    os.kill(bridge, signal.SIGSTOP)
    try:
        stalled, _ = plan(node, goal_for(tmp_path, out='stalled'))
    finally:
        os.kill(bridge, signal.SIGCONT)
    assert stalled.error.code == ErrorCode.TIMEOUT, stalled.error.message
    assert stalled.failed_stage == 'mission', stalled.failed_stage
    wait_for_log(up, log, f'mission {stalled.mission_id}: not worked on', 30)
    time.sleep(5.0)  # past the grace of a message taken late (4 s)
    assert not (tmp_path / 'stalled' / 'mission.plan').exists()
    again, _ = plan(node, goal_for(tmp_path, out='again'))
    assert again.error.code == ErrorCode.SUCCESS, f'{again.failed_stage}: {again.error}'


def replace_fields(msg, **fields):
    copy = type(msg)()
    for name in msg.get_fields_and_field_types():
        setattr(copy, name, fields.get(name, getattr(msg, name)))
    return copy


def test_progress_told_by_a_stage_keeps_its_goal_past_stage_timeout(graph, tmp_path):
    """A long stage that keeps telling its progress (an area's windows) is not a stall: with
    the pointing node stopped, progress published for the mission every 1.5 s for longer than
    stage_timeout_s keeps the goal going; the node woken, the mission succeeds."""
    _ns, node, up, _log = graph
    pointing = next(pid for pid, cmd in children(up.pid).items() if '.pointing_node' in cmd)
    missions = []
    node.create_subscription(
        MissionRequest, 'mission_request',
        lambda msg: missions.append(msg.mission_id)
        if msg.output_dir == str(tmp_path / 'told') else None, LATCHED)
    progress = node.create_publisher(StageProgress, 'scene/progress', 10)
    told = threading.Event()

    def tell():
        try:
            deadline = time.monotonic() + 30.0
            while not missions and time.monotonic() < deadline:
                time.sleep(0.05)
            until = time.monotonic() + STAGE_TIMEOUT_S + 4.0
            done = 0
            while time.monotonic() < until:
                done += 1
                progress.publish(StageProgress(mission_id=missions[-1], stage='perception',
                                               done=done, total=100, message='held by the test'))
                time.sleep(1.5)
            told.set()
        finally:
            os.kill(pointing, signal.SIGCONT)

    os.kill(pointing, signal.SIGSTOP)
    teller = threading.Thread(target=tell)
    teller.start()
    begun = time.monotonic()
    result, feedback = plan(node, goal_for(tmp_path, out='told'))
    teller.join()
    assert told.is_set() and time.monotonic() - begun > STAGE_TIMEOUT_S
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    assert any(f.message == 'perception: held by the test' for f in feedback)
