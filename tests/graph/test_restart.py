"""Stages restarted by the supervisor (kill -9) finish the missions in flight and leave finished
ones alone: their latched history is worked on only for missions the mission node still runs."""
import os
import shutil
import signal
import threading

import pytest
from vlpa_interfaces.msg import ErrorCode

from graph_helpers import children, goal_for, plan, running_graph, wait_for_log

STAGES = ('pointing', 'tsp', 'astar', 'bridge')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    with running_graph(tmp_path_factory.mktemp('graph')) as running:
        yield running


def _stage_pids(up) -> dict[str, int]:
    return {name: pid for pid, cmd in children(up.pid).items() for name in STAGES
            if f'.{name}_node' in cmd}


def test_restarted_stages_do_not_replan_a_finished_mission(graph, tmp_path):
    _ns, node, up, log = graph
    done, _ = plan(node, goal_for(tmp_path, out='first'))
    assert done.error.code == ErrorCode.SUCCESS, done.error.message
    shutil.rmtree(tmp_path / 'first')
    pids = _stage_pids(up)
    assert sorted(pids) == sorted(STAGES)
    # Downstream first, so that each stage's input is still latched by the stage before it.
    for name in reversed(STAGES):
        os.kill(pids[name], signal.SIGKILL)
        # The restarted stage receives the finished mission's latched input and skips it.
        wait_for_log(up, log, f'.{name}]: mission {done.mission_id}: not worked on', 60)
    assert not (tmp_path / 'first').exists(), 'a restarted stage re-planned a finished mission'
    again, _ = plan(node, goal_for(tmp_path, out='second'))
    assert again.error.code == ErrorCode.SUCCESS, again.error.message
    assert not (tmp_path / 'first').exists()


def test_a_stage_killed_mid_mission_resumes_it_after_its_restart(graph, tmp_path):
    _ns, node, up, log = graph
    tsp = _stage_pids(up)['tsp']
    scenes = log.read_text().count(' obstacles')  # pointing logs each scene it publishes
    os.kill(tsp, signal.SIGSTOP)  # the next scene waits for it: its mission is in ordering

    def kill_in_ordering():
        try:
            wait_for_log(up, log, ' obstacles', 60, count=scenes + 1)
        finally:
            os.kill(tsp, signal.SIGKILL)
    killer = threading.Thread(target=kill_in_ordering)
    killer.start()
    result, _ = plan(node, goal_for(tmp_path))
    killer.join()
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    assert f'mission {result.mission_id}: resuming (latched, still in flight)' in log.read_text()
    assert (tmp_path / 'out' / 'mission.plan').is_file()
