"""`vlpa upload` logic against the MAVSDK vehicle process."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.wire import to_wire
from vlpa_bridge.qgc_files import write_plan, write_waypoints
from vlpa_bridge.upload_cli import upload_main

from bridge_helpers import HOME, free_udp_port

BRIDGE_SRC = Path(__file__).resolve().parents[2] / 'src' / 'vlpa_bridge'


@pytest.fixture
def mission(route):
    return build_mission(HOME, route, [10, 40, 70],
                         MissionOptions(home_alt_amsl_m=259.26, fly_around=True))


@pytest.mark.parametrize('suffix, writer', [('.plan', write_plan),
                                            ('.waypoints', write_waypoints)])
def test_upload_file_to_the_vehicle(vehicle, mission, tmp_path, capsys, suffix, writer):
    path = tmp_path / f'mission{suffix}'
    writer(path, mission)
    status = upload_main([str(path), '--connection', vehicle.url, '--timeout', '5'])
    out = capsys.readouterr()
    assert status == 0, out.err
    assert 'readback verified' in out.out
    received = vehicle.wait_for('mission')['items']
    sent = to_wire(mission, 'ardupilot')
    assert [(i['seq'], i['command'], i['x'], i['y']) for i in received] == \
        [(w.seq, w.command, w.x, w.y) for w in sent]


def test_px4_convention_sends_no_home(vehicle, mission, tmp_path):
    path = tmp_path / 'mission.plan'
    write_plan(path, mission, firmware='px4')
    assert upload_main([str(path), '--connection', vehicle.url, '--convention', 'px4']) == 0
    received = vehicle.wait_for('mission')['items']
    assert len(received) == len(mission.items)
    assert received[0]['command'] == mission.items[0].command


def test_no_vehicle_fails_with_the_code_name(mission, tmp_path, capsys):
    path = tmp_path / 'mission.waypoints'
    write_waypoints(path, mission)
    url = f'udpout:127.0.0.1:{free_udp_port()}'
    assert upload_main([str(path), '--connection', url, '--timeout', '0.5']) == 1
    assert 'NOT_READY' in capsys.readouterr().err


def test_missing_file_fails_before_connecting(tmp_path, capsys):
    status = upload_main([str(tmp_path / 'none.plan'), '--connection', 'udpout:127.0.0.1:9'])
    assert status == 1
    assert 'FILE_ERROR' in capsys.readouterr().err


def test_too_high_mission_is_refused(mission, tmp_path, capsys):
    path = tmp_path / 'mission.plan'
    write_plan(path, mission)
    status = upload_main([str(path), '--connection', 'udpout:127.0.0.1:9',
                          '--max-altitude', '50'])
    assert status == 1
    assert 'LIMIT_VIOLATION' in capsys.readouterr().err


def test_bad_connection_url(mission, tmp_path, capsys):
    path = tmp_path / 'mission.plan'
    write_plan(path, mission)
    assert upload_main([str(path), '--connection', 'bluetooth:x']) == 1
    assert 'INVALID_INPUT' in capsys.readouterr().err


def test_upload_of_a_benchmark_human_plan_in_a_separate_process(vehicle):
    human = Path('/work/shared/benchmark/nano30/human_avoid_lakes/3.waypoints')
    if not human.exists():
        pytest.skip(f'benchmark data absent: {human}')
    env = dict(os.environ, PYTHONPATH=str(BRIDGE_SRC))
    code = ('import sys; from vlpa_bridge.upload_cli import upload_main; '
            'sys.exit(upload_main(sys.argv[1:]))')
    done = subprocess.run([sys.executable, '-c', code, str(human), '--connection', vehicle.url],
                          env=env, capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr
    received = vehicle.wait_for('mission')['items']
    lines = human.read_text().splitlines()[1:]
    assert len(received) == len(lines)
    assert [i['x'] for i in received[1:]] == [round(float(line.split()[8]) * 1e7)
                                              for line in lines[1:]]


def _write_waypoints_rows(path, home_alt, rows):
    lines = ['QGC WPL 110', f'0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t{home_alt}\t1']
    lines += [f'{i}\t0\t{frame}\t{command}\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t{alt}\t1'
              for i, (frame, command, alt) in enumerate(rows, start=1)]
    path.write_text('\n'.join(lines) + '\n')


@pytest.mark.parametrize('home_alt, rows, words', [
    (259.0, [(0, 22, 300.0), (0, 16, 80.0), (0, 21, 0.0)], '179.0 m below home'),
    (259.0, [(3, 22, 30.0), (3, 16, -40.0)], '40.0 m below home'),
    (259.0, [(3, 22, 30.0), (0, 21, 0.0)], '259.0 m below home'),
])
def test_underground_file_missions_are_refused_before_connecting(tmp_path, capsys, home_alt,
                                                                 rows, words):
    path = tmp_path / 'low.waypoints'
    _write_waypoints_rows(path, home_alt, rows)
    assert upload_main([str(path), '--connection', 'udpout:127.0.0.1:9']) == 1
    err = capsys.readouterr().err
    assert 'LIMIT_VIOLATION' in err and words in err


def test_amsl_plan_without_a_home_altitude_is_refused(tmp_path, capsys):
    mission = build_mission(HOME, [HOME, (HOME[0] - 0.001, HOME[1]), HOME], [1],
                            MissionOptions(altitude_frame='amsl', altitude_m=340.0,
                                           home_alt_amsl_m=259.0))
    path = tmp_path / 'amsl.plan'
    write_plan(path, mission)
    data = json.loads(path.read_text())
    data['mission']['plannedHomePosition'][2] = None
    path.write_text(json.dumps(data))
    assert upload_main([str(path), '--connection', 'udpout:127.0.0.1:9']) == 1
    err = capsys.readouterr().err
    assert 'INVALID_MISSION' in err and 'AMSL altitudes need the home altitude AMSL' in err


def test_the_minimum_altitude_is_an_option(tmp_path, capsys):
    path = tmp_path / 'low.waypoints'
    _write_waypoints_rows(path, 259.0, [(3, 22, 30.0), (3, 16, 30.0), (3, 21, 0.0)])
    assert upload_main([str(path), '--connection', 'udpout:127.0.0.1:9',
                        '--min-altitude', '40']) == 1
    assert 'under the minimum of 40.0 m' in capsys.readouterr().err
