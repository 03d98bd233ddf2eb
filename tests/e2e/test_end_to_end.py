"""The product as a user runs it: `vlpa up` (every node its own process, a MAVSDK vehicle on
the bridge's link) and `vlpa plan` clients in further processes, on the bundled example tile.

Asserts the files (QGC JSON, pymavlink's own WPL reader), a collision-free path, every target
visited, the upload verified on the vehicle, error codes for bad input while the graph keeps
serving, and two missions at once that do not mix.
"""
import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid

import cv2
import pytest
import rclpy
import yaml
from pymavlink import mavwp
from vlpa_interfaces.msg import Route
from vlpa_planning.conversions import georef_from_msg, obstacle_grid, path_to_pixels
from vlpa_planning.ros_common import LATCHED

from bridge.bridge_helpers import Vehicle, free_udp_port
from vlpa_bringup import cli
from vlpa_bringup.graph import default_params_file
from vlpa_perception.synthetic import make_tile

EXAMPLE = json.load(open(os.path.join(cli.EXAMPLE_DIR, 'example.json')))
TILE = os.path.join(cli.EXAMPLE_DIR, EXAMPLE['image'])
BOUNDS = ','.join(str(v) for v in EXAMPLE['bounds'])


@pytest.fixture(scope='module')
def vehicle():
    v = Vehicle(free_udp_port())
    yield v
    v.stop()


@pytest.fixture(scope='module')
def graph(tmp_path_factory, vehicle):
    folder = tmp_path_factory.mktemp('e2e')
    params = yaml.safe_load(open(default_params_file()))
    params['/**/bridge']['ros__parameters']['connection_url'] = vehicle.url
    # MAVSDK's MissionRawServer takes a fence (or rally) upload as the mission: fences and rally
    # points go to pymavlink vehicles only (tests/bridge/test_firmware_storage.py)
    params['/**/bridge']['ros__parameters']['upload_fence'] = False
    params['/**/bridge']['ros__parameters']['upload_rally'] = False
    with open(folder / 'params.yaml', 'w') as f:
        yaml.safe_dump(params, f)
    namespace = f'/vlpa_e{uuid.uuid4().hex[:6]}'
    log = folder / 'up.log'
    with open(log, 'w') as out:
        up = subprocess.Popen([sys.executable, '-m', 'vlpa_bringup.cli', 'up', '--namespace',
                               namespace, '--params', str(folder / 'params.yaml')],
                              stdout=out, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while 'vlpa up: ready' not in log.read_text():
        assert up.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.2)
    yield namespace, folder, log
    up.send_signal(signal.SIGTERM)
    up.wait(timeout=15)


def plan(namespace, out, instruction=EXAMPLE['instruction'], image=TILE, *extra):
    return subprocess.run(
        [sys.executable, '-m', 'vlpa_bringup.cli', 'plan', '--image', str(image), '--bounds',
         BOUNDS, '--instruction', instruction, '--out', str(out), '--namespace', namespace,
         *extra], capture_output=True, text=True, timeout=180)


def refined_routes(namespace) -> dict[str, Route]:
    """The latched route/refined messages of the graph, by mission id."""
    rclpy.init()
    node = rclpy.create_node('e2e_reader', namespace=namespace)
    routes = {}
    node.create_subscription(Route, 'route/refined',
                             lambda m: routes.__setitem__(m.mission_id, m), LATCHED)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.shutdown()
    return routes


def assert_collision_free(route: Route) -> None:
    grid = obstacle_grid(route, 5.0, 5.0, 28.0)
    georef = georef_from_msg(route.georef)
    pixels = path_to_pixels(route.path, georef, (route.home.latitude, route.home.longitude))
    for (x0, y0), (x1, y1) in zip(pixels, pixels[1:]):
        steps = max(2, int(max(abs(x1 - x0), abs(y1 - y0)) * 2))
        for k in range(steps + 1):
            t = k / steps
            assert grid.is_free(x0 + t * (x1 - x0), y0 + t * (y1 - y0)), \
                f'path crosses an obstacle near ({x0:.0f}, {y0:.0f})'


def test_plan_upload_and_verify_on_the_vehicle(graph, vehicle, tmp_path):
    namespace, _folder, log = graph
    uploads_before = sum(e['event'] == 'mission' for e in vehicle.events)
    run = plan(namespace, tmp_path / 'out', EXAMPLE['instruction'], TILE, '--upload')
    assert run.returncode == 0, run.stdout + run.stderr + log.read_text()
    # Live feedback is an action's feedback topic: shown as it comes, in order, but under load
    # a line can be missed (seen here in two of four full runs), so every stage's time
    # is checked in summary.json, which the result guarantees.
    lines = [line for line in run.stdout.splitlines() if line.startswith('[')]
    progress = [int(line.split('%')[0].split()[-1]) for line in lines]
    assert lines and progress == sorted(progress), run.stdout
    assert {line.split(']')[1].split()[0] for line in lines} <= {
        'perception', 'ordering', 'refinement', 'mission', 'upload', 'done'}
    out = tmp_path / 'out'
    plan_json = json.loads((out / 'mission.plan').read_text())
    assert plan_json['fileType'] == 'Plan' and plan_json['mission']['version'] == 2
    items = plan_json['mission']['items']
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(out / 'mission.waypoints')) == len(items) + 1
    # this test's upload, not one an earlier test left on the vehicle's event stream
    deadline = time.monotonic() + 10.0
    while sum(e['event'] == 'mission' for e in vehicle.events) <= uploads_before:
        assert time.monotonic() < deadline, 'the vehicle reported no new mission'
        time.sleep(0.05)
    received = [e for e in vehicle.events if e['event'] == 'mission'][-1]
    assert received['result'] == 'SUCCESS'
    flight = [i for i in received['items'] if i['seq'] > 0]  # ArduPilot: seq 0 is home
    assert [i['command'] for i in flight] == [it['command'] for it in items]
    assert [(i['x'], i['y']) for i in flight] == \
        [(round((it['params'][4] or 0.0) * 1e7), round((it['params'][5] or 0.0) * 1e7))
         for it in items]

    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary['stage_times_s']) == {'perception', 'ordering', 'refinement', 'mission',
                                             'upload'}
    route = refined_routes(namespace)[summary['mission_id']]
    assert sorted(route.order) == list(range(len(route.targets))) and len(route.targets) >= 10
    assert summary['targets_visited'] == summary['targets_found'] == len(route.targets)
    assert route.closed and summary['length_m'] == pytest.approx(route.length_m)
    assert_collision_free(route)
    assert (out / 'route.png').stat().st_size > 100_000


def test_a_flight_limit_plans_sorties_and_uploads_the_one_asked_for(graph, vehicle, tmp_path):
    namespace, _folder, log = graph
    run = plan(namespace, tmp_path / 'out', EXAMPLE['instruction'], TILE, '--max-flight-km',
               '2.5', '--upload', '--sortie', '2')
    assert run.returncode == 0, run.stdout + run.stderr + log.read_text()
    assert 'sorties of at most 2.5 km' in run.stdout
    out = tmp_path / 'out'
    summary = json.loads((out / 'summary.json').read_text())
    assert len(summary['sorties']) >= 2 and summary['max_flight_m'] == 2500.0
    assert all(s['length_m'] <= 2500.0 for s in summary['sorties'])
    plans = [json.loads((out / f'mission_{k}.plan').read_text())['mission']['items']
             for k in (1, 2)]
    assert plans[0] != plans[1]
    flight = [i for i in vehicle.mission() if i.seq > 0]  # ArduPilot: seq 0 is home
    assert [i.command for i in flight] == [it['command'] for it in plans[1]]
    assert [(i.x, i.y) for i in flight] == \
        [(round((it['params'][4] or 0.0) * 1e7), round((it['params'][5] or 0.0) * 1e7))
         for it in plans[1]]


def test_options_for_a_graph_of_its_own_are_refused_on_a_running_graph(graph, vehicle,
                                                                       tmp_path):
    namespace, _folder, _log = graph
    run = plan(namespace, tmp_path / 'x', EXAMPLE['instruction'], TILE,
               '--connection', vehicle.url)
    assert run.returncode == 1 and '--connection apply to a graph started' in run.stdout


def test_bad_input_returns_its_code_and_the_graph_keeps_serving(graph, tmp_path):
    namespace, _folder, _log = graph
    broken = tmp_path / 'broken.png'
    broken.write_bytes(b'\x89PNG\r\n\x1a\n not really a png')
    run = plan(namespace, tmp_path / 'a', EXAMPLE['instruction'], broken)
    assert run.returncode == 1 and 'BAD_IMAGE' in run.stderr, run.stdout + run.stderr
    run = plan(namespace, tmp_path / 'b', 'Take some nice pictures, thanks.')
    assert run.returncode == 1 and 'INSTRUCTION_NOT_UNDERSTOOD' in run.stdout, run.stdout
    run = plan(namespace, tmp_path / 'c')
    assert run.returncode == 0, run.stdout


def test_two_missions_at_once_do_not_mix(graph, tmp_path):
    namespace, _folder, _log = graph
    image, truth = make_tile(seed=36, size=512)
    other = tmp_path / 'other.png'
    cv2.imwrite(str(other), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    runs = {}

    def go(name, tile):
        runs[name] = plan(namespace, tmp_path / name, EXAMPLE['instruction'], tile)
    threads = [threading.Thread(target=go, args=('example', TILE)),
               threading.Thread(target=go, args=('other', other))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    summaries = {}
    for name, run in runs.items():
        assert run.returncode == 0, run.stdout + run.stderr
        summaries[name] = json.loads((tmp_path / name / 'summary.json').read_text())
    alone = plan(namespace, tmp_path / 'alone', EXAMPLE['instruction'], other)
    assert alone.returncode == 0
    expected = json.loads((tmp_path / 'alone' / 'summary.json').read_text())
    assert summaries['example']['mission_id'] != summaries['other']['mission_id']
    assert summaries['other']['targets_found'] == expected['targets_found']
    assert summaries['other']['length_m'] == pytest.approx(expected['length_m'])
    assert summaries['example']['targets_found'] != summaries['other']['targets_found']


def test_plan_record_writes_a_bag_an_independent_reader_reads(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    namespace = f'/vlpa_r{uuid.uuid4().hex[:6]}'
    bag = tmp_path / 'bag'
    run = plan(namespace, tmp_path / 'out', EXAMPLE['instruction'], TILE, '--record', str(bag))
    assert run.returncode == 0, run.stdout + run.stderr
    assert yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['version'] == 9
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    seen = {}
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        for _schema, channel, _message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen.setdefault(channel.topic, []).append(decoded)
    for topic in ('mission_request', 'scene', 'route/ordered', 'route/refined', 'path', 'grid',
                  'mission/status'):
        assert seen.get(f'{namespace}/{topic}'), f'{topic} not recorded: {sorted(seen)}'
    refined = seen[f'{namespace}/route/refined'][-1]
    assert refined.mission_id == summary['mission_id']
    assert refined.length_m == pytest.approx(summary['length_m'])
