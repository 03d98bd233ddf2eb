"""The graph driven by the real `ros2` command line, as a ROS user drives it.

ros2cli (jazzy) has no wheel: the tests build it from the upstream sources in
../shared/vendor/ros2cli into a temporary folder (its build.sh; they are never copied here) and
run each command as its own process against `vlpa up`: node list, param get and set (a value
out of its declared range refused), a service call, an action goal with its feedback, and a
latched output echoed after the fact.
"""
import os
import re
import shlex
import subprocess
from pathlib import Path

import cv2
import pytest

from graph_helpers import BOUNDS, PAPER_INSTRUCTION, running_graph
from vlpa_perception.synthetic import make_tile

VENDOR = Path(__file__).resolve().parents[3] / 'shared' / 'vendor' / 'ros2cli'
pytestmark = pytest.mark.skipif(not (VENDOR / 'build.sh').is_file(),
                                reason='needs ../shared/vendor/ros2cli (the upstream sources)')


@pytest.fixture(scope='module')
def ros2(tmp_path_factory):
    """ros2(*args) -> CompletedProcess of `ros2 args...` in a shell that sourced the build."""
    prefix = tmp_path_factory.mktemp('ros2cli')
    built = subprocess.run([str(VENDOR / 'build.sh'), str(prefix)], capture_output=True,
                           text=True, timeout=600)
    assert built.returncode == 0, built.stdout + built.stderr
    setup = shlex.quote(str(prefix / 'install' / 'setup.bash'))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    def run(*args, timeout=90):
        command = f'source {setup} && ros2 ' + ' '.join(shlex.quote(a) for a in args)
        return subprocess.run(['bash', '-c', command], capture_output=True, text=True,
                              timeout=timeout, env=env)
    return run


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    with running_graph(tmp_path_factory.mktemp('cli')) as (namespace, _node, _up, _log):
        yield namespace


def test_node_list_shows_the_graph(ros2, graph):
    listed = ros2('node', 'list', '--no-daemon', '--spin-time', '10')
    assert listed.returncode == 0, listed.stderr
    names = set(listed.stdout.split())
    for node in ('pointing', 'tsp', 'astar', 'bridge', 'mission'):
        assert f'{graph}/{node}' in names, listed.stdout


def test_param_get_set_and_a_value_out_of_range_refused(ros2, graph):
    def param(verb, *args):
        # each call is a new process that must discover the node: up to 20 s, not the 1 s
        # default, which a clean-clone run once missed ("Node not found")
        return ros2('param', verb, '--timeout', '20', f'{graph}/tsp', *args)
    got = param('get', 'time_budget_s')
    assert got.returncode == 0 and 'Double value is: 0.3' in got.stdout, got.stdout + got.stderr
    assert 'Set parameter successful' in param('set', 'time_budget_s', '0.5').stdout
    assert 'Double value is: 0.5' in param('get', 'time_budget_s').stdout
    refused = param('set', 'time_budget_s', '100.0')
    assert 'Setting parameter failed' in refused.stderr and 'out of range' in refused.stderr, \
        refused.stdout + refused.stderr
    assert 'Double value is: 0.5' in param('get', 'time_budget_s').stdout
    described = param('describe', 'routing_budget_s')
    assert 'PyVRP' in described.stdout, described.stdout + described.stderr


def test_service_call_parses_an_instruction(ros2, graph):
    answer = ros2('service', 'call', f'{graph}/parse_instruction',
                  'vlpa_interfaces/srv/ParseInstruction',
                  "{instruction: 'survey all barns at 300 ft'}")
    assert answer.returncode == 0, answer.stderr
    assert "targets=['building']" in answer.stdout, answer.stdout
    assert re.search(r'altitude_m=91\.44', answer.stdout), answer.stdout


def test_action_goal_with_feedback_then_its_latched_route_echoed(ros2, graph, tmp_path):
    image, _ = make_tile(seed=34, size=512)
    tile = tmp_path / 'tile.png'
    cv2.imwrite(str(tile), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    nw_lat, nw_lon, se_lat, se_lon = BOUNDS
    goal = (f"{{instruction: '{PAPER_INSTRUCTION}', image_path: '{tile}', "
            f"output_dir: '{tmp_path / 'mission'}', georef: {{nw_lat: {nw_lat}, "
            f"nw_lon: {nw_lon}, se_lat: {se_lat}, se_lon: {se_lon}, width_px: 512, "
            f"height_px: 512}}}}")
    sent = ros2('action', 'send_goal', '--feedback', f'{graph}/plan_mission',
                'vlpa_interfaces/action/PlanMission', goal, timeout=240)
    assert sent.returncode == 0, sent.stdout + sent.stderr
    assert 'Goal accepted' in sent.stdout, sent.stdout
    assert 'Goal finished with status: SUCCEEDED' in sent.stdout, sent.stdout
    # feedback is a topic: a message can be missed under load, or come after the result, which
    # ends the CLI (seen here once in a clean clone: refinement's), as in test_graph
    stages = re.findall(r"stage: (\w+)", sent.stdout)
    known = ['perception', 'ordering', 'refinement', 'mission', 'done']
    assert len(set(stages)) >= 2 and set(stages) <= set(known), stages
    assert [known.index(s) for s in stages] == sorted(known.index(s) for s in stages), stages
    mission_id = re.search(r"mission_id: (\w+)", sent.stdout).group(1)
    assert (tmp_path / 'mission' / 'mission.plan').is_file()
    echoed = ros2('topic', 'echo', '--once', '--qos-durability', 'transient_local',
                  '--qos-reliability', 'reliable', '--field', 'mission_id',
                  f'{graph}/route/refined', 'vlpa_interfaces/msg/Route')
    assert echoed.returncode == 0, echoed.stderr
    assert mission_id in echoed.stdout, (mission_id, echoed.stdout)
