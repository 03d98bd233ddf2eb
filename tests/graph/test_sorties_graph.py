"""Sorties through the whole graph over real DDS: an instruction with a flight limit gives one
complete file pair per sortie, each within the limit as read back independently, summary.json
lists them, and a limit no flight can keep names the target."""
import json
import math

import pytest
import rclpy
from nav_msgs.msg import Path
from vlpa_interfaces.msg import ErrorCode

from graph_helpers import goal_for, plan, running_graph
from vlpa_planning.conversions import sortie_path
from vlpa_planning.ros_common import LATCHED
from sortie_readback import flight_length_m

LIMIT_M = 3000.0
INSTRUCTION = ('Fly around each building at a height of 60 m, return to home and land. '
               'Avoid lakes. Each flight at most 3 km.')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    with running_graph(tmp_path_factory.mktemp('sorties')) as running:
        yield running


def test_a_flight_limit_gives_complete_sortie_files_within_it(graph, tmp_path):
    _ns, node, _up, _log = graph
    result, _feedback = plan(node, goal_for(tmp_path, INSTRUCTION))
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    route = result.route
    assert route.options.max_flight_m == LIMIT_M and route.closed
    count = len(route.sortie_starts)
    assert count >= 2 and len(route.sortie_lengths_m) == count
    out = tmp_path / 'out'
    assert not (out / 'mission.plan').exists()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['max_flight_m'] == LIMIT_M
    assert [s['index'] for s in summary['sorties']] == list(range(1, count + 1))
    assert summary['files'] == summary['sorties'][0]['files']
    visited = []
    for k, sortie in enumerate(summary['sorties'], start=1):
        files = sortie['files']
        assert files == {'plan': str(out / f'mission_{k}.plan'),
                         'waypoints': str(out / f'mission_{k}.waypoints')}
        plan_items = json.loads((out / f'mission_{k}.plan').read_text())['mission']['items']
        flown, centres, items = flight_length_m(files['waypoints'])
        assert len(plan_items) == len(items) == sortie['mission_items']
        assert flown <= LIMIT_M + 0.01  # 1e-8 degree rounding in the file
        assert flown == pytest.approx(sortie['length_m'], abs=0.01)
        assert len(centres) == len(sortie['targets'])  # every target orbited
        visited += sortie['targets']
    assert sorted(visited) == list(range(summary['targets_found']))
    assert visited == list(route.order)
    # the path topic (latched) shows the first sortie, home to home: this mission's path is
    # the one stamped as its route (the topic keeps earlier missions' too)
    paths = []
    subscription = node.create_subscription(Path, 'path', paths.append, LATCHED)
    for _ in range(100):
        if any(p.header.stamp == route.path.header.stamp for p in paths):
            break
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_subscription(subscription)
    ours = [p for p in paths if p.header.stamp == route.path.header.stamp]
    first = [(p.pose.position.x, p.pose.position.y) for p in sortie_path(route, 0)[0]]
    assert ours and [(p.pose.position.x, p.pose.position.y) for p in ours[-1].poses] == first
    assert first[0] == first[-1] and len(first) < len(route.path.poses)
    assert sorted(str(p) for p in result.output_files) == sorted(
        [str(out / f'mission_{k}.{ext}') for k in range(1, count + 1)
         for ext in ('plan', 'waypoints')] + [str(out / 'route.png'), str(out / 'summary.json')])


def test_a_goal_limit_no_flight_can_keep_names_the_target(graph, tmp_path):
    _ns, node, _up, _log = graph
    goal = goal_for(tmp_path, INSTRUCTION)
    goal.max_flight_m = 50.0  # over the instruction's 3 km
    result, _feedback = plan(node, goal)
    assert result.error.code == ErrorCode.NO_VALID_PATH and result.failed_stage == 'ordering'
    assert 'no flight of at most 50.0 reaches and returns from target 0 (' in \
        result.error.message
    assert not (tmp_path / 'out' / 'summary.json').exists()


def test_without_a_limit_one_flight_as_before_and_a_list_of_one(graph, tmp_path):
    _ns, node, _up, _log = graph
    result, _feedback = plan(node, goal_for(tmp_path, INSTRUCTION.replace(
        ' Each flight at most 3 km.', '')))
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    route = result.route
    assert list(route.sortie_starts) == [0] and list(route.sortie_pose_starts) == [0]
    out = tmp_path / 'out'
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['max_flight_m'] is None
    files = {'plan': str(out / 'mission.plan'), 'waypoints': str(out / 'mission.waypoints')}
    assert summary['files'] == files
    [sortie] = summary['sorties']
    assert sortie['files'] == files and sortie['targets'] == list(route.order)
    flown, centres, _items = flight_length_m(files['waypoints'])
    assert len(centres) == len(route.order)
    assert flown == pytest.approx(sortie['length_m'], abs=0.01)
    assert sortie['length_m'] == pytest.approx(summary['length_m'] + len(centres) * 2 * math.pi
                                               * route.options.orbit_radius_m)
