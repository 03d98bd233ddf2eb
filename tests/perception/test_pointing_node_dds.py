"""The pointing node in its own process over real DDS, driven from this test process.

It starts ``python -m vlpa_perception.pointing_node`` (classical backend) in a unique namespace
(tests/conftest.py isolates the DDS domain) and checks point_objects (image message and path,
lat/lon from a geo-reference), the error codes of bad images and labels with the node still
serving afterwards, parse_instruction, and mission_request -> latched scene, also from a GeoTIFF
that brings its own geo-reference.
"""
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

import cv2
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('vlpa_interfaces')

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from vlpa_interfaces.msg import ErrorCode, GeoReference, MissionRequest, Scene  # noqa: E402
from vlpa_interfaces.srv import ParseInstruction, PointObjects  # noqa: E402

from raster_helpers import UTM16N, pyproj_latlon, write_geotiff  # noqa: E402
from vlpa_perception.ros_image import image_to_msg  # noqa: E402
from vlpa_perception.synthetic import make_tile  # noqa: E402
from vlpa_planning.geo import GeoReference as Geo  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PAPER_INSTRUCTION = ('Create a flight plan for the quadcopter to fly around each building at a '
                     'height of 100 m, return to home, and land at the take-off point. '
                     'Avoid lakes.')
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIZE = 512


def _inside(polygon, x, y, margin=0.0):
    contour = np.asarray(polygon, np.float32).reshape(-1, 1, 2)
    return cv2.pointPolygonTest(contour, (float(x), float(y)), True) >= -margin


@pytest.fixture(scope='module')
def tile():
    """The first synthetic tile with a lake and at least three buildings."""
    for seed in range(10, 40):
        image, truth = make_tile(seed=seed, size=SIZE)
        if truth.lakes and len(truth.buildings) >= 3:
            return image, truth
    pytest.fail('no synthetic tile with a lake and three buildings')


@pytest.fixture(scope='module')
def georef_msg():
    return GeoReference(nw_lat=42.8845, nw_lon=-85.4235, se_lat=42.8775, se_lon=-85.4143,
                        width_px=SIZE, height_px=SIZE)


def _start_node(namespace: str, log: Path, *params: str) -> subprocess.Popen:
    env = dict(os.environ, HF_HUB_OFFLINE='1')
    src = [str(REPO / 'src' / pkg) for pkg in ('vlpa_perception', 'vlpa_planning')]
    env['PYTHONPATH'] = os.pathsep.join(src + [env.get('PYTHONPATH', '')])
    command = [sys.executable, '-m', 'vlpa_perception.pointing_node', '--ros-args',
               '-r', f'__ns:={namespace}']
    for param in params:
        command += ['-p', param]
    with open(log, 'w') as out:
        return subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env)


def _stop(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


@pytest.fixture(scope='module')
def node_under_test(tmp_path_factory):
    namespace = f'/pt{uuid.uuid4().hex[:8]}'
    log = tmp_path_factory.mktemp('pointing_node') / 'node.log'
    process = _start_node(namespace, log, 'backend:=classical')
    rclpy.init()
    client_node = rclpy.create_node('pointing_node_test', namespace=namespace)
    clients = {'point': client_node.create_client(PointObjects, 'point_objects'),
               'parse': client_node.create_client(ParseInstruction, 'parse_instruction')}
    for client in clients.values():
        assert client.wait_for_service(timeout_sec=20.0), \
            f'{client.srv_name} not served:\n{log.read_text()}'
    yield client_node, clients, process, log
    client_node.destroy_node()
    rclpy.shutdown()
    _stop(process)


def _call(node_under_test, name, request, timeout=20.0):
    node, clients, process, log = node_under_test
    future = clients[name].call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    assert future.done(), f'{name}: no answer in {timeout} s:\n{log.read_text()}'
    assert process.poll() is None, f'the node died:\n{log.read_text()}'
    return future.result()


def _point(node_under_test, labels, image=None, path='', georef=None):
    request = PointObjects.Request(labels=labels, image_path=str(path))
    if image is not None:
        request.image = image
    if georef is not None:
        request.georef = georef
    deadline = time.monotonic() + 15.0
    while True:
        response = _call(node_under_test, 'point', request)
        if response.error.code != ErrorCode.NOT_READY or time.monotonic() > deadline:
            return response
        time.sleep(0.2)


def _check_found(objects, truth, georef_msg):
    geo = Geo(georef_msg.nw_lat, georef_msg.nw_lon, georef_msg.se_lat, georef_msg.se_lon,
              SIZE, SIZE)
    buildings = [o for o in objects if o.label == 'building']
    water = [o for o in objects if o.label == 'water']
    hits = {i for o in buildings for i, b in enumerate(truth.buildings)
            if _inside(b.corners, o.x, o.y, margin=3.0)}
    assert len(hits) >= 0.6 * len(truth.buildings), (len(hits), len(truth.buildings))
    assert water and all(any(_inside(lake, o.x, o.y) for lake in truth.lakes) for o in water)
    for obj in objects:
        assert (obj.latitude, obj.longitude) == pytest.approx(geo.pixel_to_latlon(obj.x, obj.y),
                                                              abs=1e-12)
        assert len(obj.region.points) >= 3
    return sorted((o.label, round(o.x, 3), round(o.y, 3)) for o in objects)


def test_point_objects_on_an_image_message_and_on_a_path(node_under_test, tile, georef_msg,
                                                         tmp_path):
    image, truth = tile
    by_msg = _point(node_under_test, ['houses', 'lakes'], image=image_to_msg(image),
                    georef=georef_msg)
    assert by_msg.error.code == ErrorCode.SUCCESS, by_msg.error.message
    found_msg = _check_found(by_msg.objects, truth, georef_msg)
    path = tmp_path / 'tile.png'
    assert cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    by_path = _point(node_under_test, ['building', 'water'], path=path, georef=georef_msg)
    assert by_path.error.code == ErrorCode.SUCCESS, by_path.error.message
    assert _check_found(by_path.objects, truth, georef_msg) == found_msg
    bgr = image_to_msg(np.ascontiguousarray(image[:, :, ::-1]))
    bgr.encoding = 'bgr8'
    no_georef = _point(node_under_test, ['building'], image=bgr)
    assert no_georef.error.code == ErrorCode.SUCCESS
    assert sorted((o.label, round(o.x, 3), round(o.y, 3)) for o in no_georef.objects) == \
        [f for f in found_msg if f[0] == 'building']
    assert all(o.latitude == 0.0 and o.longitude == 0.0 for o in no_georef.objects)


def _bad_requests(tmp_path, tile):
    image, _ = tile
    corrupt = tmp_path / 'corrupt.png'
    corrupt.write_bytes(b'\x89PNG\r\n\x1a\n' + os.urandom(200))
    huge_png = tmp_path / 'huge.png'
    assert cv2.imwrite(str(huge_png), np.zeros((4, 9000, 3), np.uint8))
    wrong_encoding = image_to_msg(image)
    wrong_encoding.encoding = '16UC1'
    short = image_to_msg(image)
    short.data = bytes(short.data[:1000])
    huge_msg = image_to_msg(np.zeros((2, 9000, 3), np.uint8))
    building = ['building']
    return {
        'corrupt file': (PointObjects.Request(image_path=str(corrupt), labels=building),
                         ErrorCode.BAD_IMAGE),
        'missing file': (PointObjects.Request(image_path=str(tmp_path / 'absent.png'),
                                              labels=building), ErrorCode.BAD_IMAGE),
        'huge file': (PointObjects.Request(image_path=str(huge_png), labels=building),
                      ErrorCode.BAD_IMAGE),
        'wrong encoding': (PointObjects.Request(image=wrong_encoding, labels=building),
                           ErrorCode.BAD_IMAGE),
        'short data': (PointObjects.Request(image=short, labels=building), ErrorCode.BAD_IMAGE),
        'huge message': (PointObjects.Request(image=huge_msg, labels=building),
                         ErrorCode.BAD_IMAGE),
        'empty': (PointObjects.Request(labels=building), ErrorCode.BAD_IMAGE),
        'unknown label': (PointObjects.Request(image=image_to_msg(image), labels=['unicorn']),
                          ErrorCode.UNKNOWN_LABEL),
        'unsupported label': (PointObjects.Request(image=image_to_msg(image), labels=['roads']),
                              ErrorCode.UNKNOWN_LABEL),
        'no labels': (PointObjects.Request(image=image_to_msg(image)), ErrorCode.INVALID_INPUT),
        'georef of another size': (PointObjects.Request(
            image=image_to_msg(image), labels=building,
            georef=GeoReference(nw_lat=1.0, nw_lon=1.0, se_lat=0.0, se_lon=2.0, width_px=100,
                                height_px=100)), ErrorCode.BAD_IMAGE),
    }


def test_bad_requests_get_codes_and_the_node_keeps_serving(node_under_test, tile, tmp_path):
    for what, (request, code) in _bad_requests(tmp_path, tile).items():
        response = _call(node_under_test, 'point', request)
        assert response.error.code == code, (what, response.error)
        assert response.error.message and not response.objects, what
    image, _ = tile
    response = _point(node_under_test, ['building'], image=image_to_msg(image))
    assert response.error.code == ErrorCode.SUCCESS and response.objects


def test_parse_instruction(node_under_test):
    response = _call(node_under_test, 'parse',
                     ParseInstruction.Request(instruction=PAPER_INSTRUCTION))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    assert list(response.targets) == ['building'] and list(response.obstacles) == ['water']
    options = response.options
    assert options.fly_around and options.return_home and options.land
    assert options.altitude_m == 100.0 and options.orbit_radius_m == 30.0
    assert any('building' in r for r in response.recognised)
    for text, code in (('hello there', ErrorCode.INSTRUCTION_NOT_UNDERSTOOD),
                       ('', ErrorCode.INSTRUCTION_NOT_UNDERSTOOD),
                       ('Fly around the houses and fly over the barns',
                        ErrorCode.CONTRADICTORY_INSTRUCTION)):
        response = _call(node_under_test, 'parse', ParseInstruction.Request(instruction=text))
        assert response.error.code == code, (text, response.error)
        assert response.error.name and response.error.message


def _scene_for(node_under_test, request, timeout=20.0) -> Scene:
    node = node_under_test[0]
    scenes = []
    subscription = node.create_subscription(
        Scene, 'scene', lambda m: scenes.append(m) if m.mission_id == request.mission_id else None,
        LATCHED)
    publisher = node.create_publisher(MissionRequest, 'mission_request', LATCHED)
    publisher.publish(request)
    deadline = time.monotonic() + timeout
    while not scenes and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_subscription(subscription)
    node.destroy_publisher(publisher)
    assert scenes, f'no scene for {request.mission_id}:\n{node_under_test[3].read_text()}'
    return scenes[0]


def test_mission_request_gives_a_latched_scene(node_under_test, tile, georef_msg):
    image, truth = tile
    request = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}',
                             instruction=PAPER_INSTRUCTION, image=image_to_msg(image),
                             georef=georef_msg, has_home=True, home_lat=42.884,
                             home_lon=-85.423, output_dir='/tmp/out')
    scene = _scene_for(node_under_test, request)
    assert scene.error.code == ErrorCode.SUCCESS, scene.error.message
    assert scene.instruction == PAPER_INSTRUCTION and scene.output_dir == '/tmp/out'
    assert scene.header.frame_id == 'map'
    assert scene.georef == georef_msg
    assert (scene.home.latitude, scene.home.longitude) == (42.884, -85.423)
    assert scene.targets and all(t.label == 'building' for t in scene.targets)
    assert scene.obstacles and all(o.label == 'water' for o in scene.obstacles)
    _check_found(list(scene.targets) + list(scene.obstacles), truth, georef_msg)
    options = scene.options
    assert options.fly_around and options.return_home and options.land
    assert options.altitude_m == 100.0
    assert any('target: building' in u for u in scene.understood), scene.understood


def test_mission_request_defaults_home_and_overrides_options(node_under_test, tile,
                                                             georef_msg):
    image, _ = tile
    request = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}',
                             instruction='Fly over all houses at 50 m.',
                             image=image_to_msg(image), georef=georef_msg,
                             override_options=True)
    request.options.altitude_m = 77.0
    request.options.return_home = True
    scene = _scene_for(node_under_test, request)
    assert scene.error.code == ErrorCode.SUCCESS, scene.error.message
    geo = Geo(georef_msg.nw_lat, georef_msg.nw_lon, georef_msg.se_lat, georef_msg.se_lon,
              SIZE, SIZE)
    assert (scene.home.latitude, scene.home.longitude) == pytest.approx(
        geo.pixel_to_latlon(0.1 * SIZE, 0.1 * SIZE))
    assert math.isnan(scene.home.altitude), 'a home altitude of 0 m AMSL would count as known'
    assert scene.options.altitude_m == 77.0 and scene.options.return_home
    assert not scene.obstacles


def test_mission_request_without_targets_in_the_image(node_under_test, georef_msg):
    field = np.full((SIZE, SIZE, 3), (190, 180, 140), np.uint8)
    request = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}',
                             instruction=PAPER_INSTRUCTION, image=image_to_msg(field),
                             georef=georef_msg)
    scene = _scene_for(node_under_test, request)
    assert scene.error.code == ErrorCode.NO_TARGETS_FOUND
    assert scene.error.name == 'NO_TARGETS_FOUND' and 'building' in scene.error.message
    assert not scene.targets
    unclear = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}', instruction='hello',
                             image=image_to_msg(field), georef=georef_msg)
    assert _scene_for(node_under_test, unclear).error.code == \
        ErrorCode.INSTRUCTION_NOT_UNDERSTOOD


def _check_latlon_is_pyprojs(objects, transform):
    assert objects
    lat, lon = pyproj_latlon(UTM16N, transform, [o.x for o in objects], [o.y for o in objects])
    assert np.array([(o.latitude, o.longitude) for o in objects]) == pytest.approx(
        np.column_stack([lat, lon]), abs=1e-11)


def test_a_geotiff_brings_its_own_georeference(node_under_test, tile, georef_msg, tmp_path):
    """A GeoTIFF in UTM 16N and an empty georef: the scene carries the file's reference, every
    object's lat/lon is pyproj's conversion of its pixel, and the pixels are the PNG's."""
    image, truth = tile
    path = tmp_path / 'area.tif'
    transform = write_geotiff(path, image, UTM16N)
    request = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}',
                             instruction=PAPER_INSTRUCTION, image_path=str(path))
    scene = _scene_for(node_under_test, request)
    assert scene.error.code == ErrorCode.SUCCESS, scene.error.message
    assert (scene.georef.crs, scene.georef.width_px, scene.georef.height_px) == \
        (UTM16N, SIZE, SIZE)
    assert scene.georef.transform.tolist() == list(transform)
    objects = list(scene.targets) + list(scene.obstacles)
    _check_latlon_is_pyprojs(objects, transform)
    home = pyproj_latlon(UTM16N, transform, [0.1 * SIZE], [0.1 * SIZE])
    assert [scene.home.latitude, scene.home.longitude] == pytest.approx(
        np.concatenate(home), abs=1e-11)
    by_msg = _point(node_under_test, ['building', 'water'], image=image_to_msg(image),
                    georef=georef_msg)
    by_path = _point(node_under_test, ['building', 'water'], path=path)
    assert by_path.error.code == ErrorCode.SUCCESS, by_path.error.message
    assert [(o.label, o.x, o.y) for o in by_path.objects] == \
        [(o.label, o.x, o.y) for o in by_msg.objects]
    _check_latlon_is_pyprojs(by_path.objects, transform)


def test_a_contradicting_or_missing_georeference_is_invalid_input(node_under_test, tile,
                                                                  georef_msg, tmp_path):
    image, _ = tile
    tif = tmp_path / 'area.tif'
    write_geotiff(tif, image, UTM16N)
    png = tmp_path / 'tile.png'
    assert cv2.imwrite(str(png), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    for path, georef, says in ((tif, georef_msg, "the request's georef contradicts the "
                                f'geo-reference of {tif} (GeoTIFF tags, EPSG:32616'),
                               (png, GeoReference(), "no geo-reference: the request's georef "
                                f'is empty and {png} has none of its own')):
        request = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}',
                                 instruction=PAPER_INSTRUCTION, image_path=str(path),
                                 georef=georef)
        scene = _scene_for(node_under_test, request)
        assert scene.error.code == ErrorCode.INVALID_INPUT, scene.error.message
        assert scene.error.message.startswith(says), scene.error.message
        assert not scene.targets


def _until_loaded(node, process, log, request, timeout=40.0):
    """Call point_objects until the answer is not NOT_READY; the codes seen, the last answer."""
    clients = {'point': node.create_client(PointObjects, 'point_objects')}
    assert clients['point'].wait_for_service(timeout_sec=20.0), log.read_text()
    codes = []
    deadline = time.monotonic() + timeout
    while not codes or codes[-1] == ErrorCode.NOT_READY:
        assert time.monotonic() < deadline, (codes, log.read_text())
        response = _call((node, clients, process, log), 'point', request)
        codes.append(response.error.code)
        time.sleep(0.5)
    assert set(codes[:-1]) <= {ErrorCode.NOT_READY}
    return codes, response


@pytest.mark.parametrize('backend, params, expected', [
    pytest.param('owlv2', ['detector_threshold:=0.0'], ErrorCode.SUCCESS, id='owlv2-tiny'),
    pytest.param('molmo', [], ErrorCode.BACKEND_FAILURE, id='molmo-no-model')])
def test_transformers_backend_through_the_node(node_under_test, tile, tmp_path, backend, params,
                                               expected):
    """owlv2 with a tiny random checkpoint given as `model` answers NOT_READY while it loads,
    then boxes; molmo without a model fails to load: BACKEND_FAILURE, and the node answers."""
    if backend == 'owlv2':
        pytest.importorskip('torch')
        pytest.importorskip('transformers')
        from test_detector_backends import _save_owlv2
        _save_owlv2(tmp_path)
        params = params + [f'model:={tmp_path}']
    namespace = f'/pt{uuid.uuid4().hex[:8]}'
    log = tmp_path / 'node.log'
    process = _start_node(namespace, log, f'backend:={backend}', *params)
    node = rclpy.create_node('backend_node_test', namespace=namespace)
    try:
        image, _ = tile
        request = PointObjects.Request(image=image_to_msg(image), labels=['building'])
        codes, response = _until_loaded(node, process, log, request)
        assert codes[-1] == expected, response.error.message
        if expected == ErrorCode.SUCCESS:
            assert response.objects and all(o.label == 'building' for o in response.objects)
            assert all(0 <= o.x < SIZE and 0 <= o.y < SIZE and len(o.region.points) == 4
                       for o in response.objects)
        else:
            assert 'failed to load' in response.error.message
            assert 'model_path is required' in response.error.message
            assert _until_loaded(node, process, log, request)[0] == [expected]
    finally:
        node.destroy_node()
        _stop(process)


def _parse_until_loaded(node, process, log, text, timeout=40.0):
    """Parse until the parser has loaded. A request is asked again when its answer does not
    come: a service that takes a request before it has discovered the client's response
    reader cannot send the answer (Fast DDS logs "failed to send response"; seen under load)."""
    client = node.create_client(ParseInstruction, 'parse_instruction')
    assert client.wait_for_service(timeout_sec=20.0), log.read_text()
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(ParseInstruction.Request(instruction=text))
        rclpy.spin_until_future_complete(node, future, timeout_sec=5.0)
        assert process.poll() is None, f'the node died:\n{log.read_text()}'
        if future.done() and future.result().error.code != ErrorCode.NOT_READY:
            return future.result()
        assert time.monotonic() < deadline, f'parse: no answer:\n{log.read_text()}'
        time.sleep(0.3)


@pytest.mark.parametrize('parser', ['remote_llm', 'llm-no-model'])
def test_llm_instruction_parser_through_the_node(node_under_test, tile, tmp_path, parser):
    """remote_llm asks the stand-in OpenAI-compatible server of test_remote.py (in place of a
    real one) and answers its JSON as a mission; llm without a model fails to load: every parse
    is BACKEND_FAILURE while point_objects keeps serving."""
    from test_remote import StandInServer
    server = StandInServer()
    reply = ('{"targets": ["houses"], "obstacles": ["lakes"], "altitude_m": 70, '
             '"fly_around": true, "return_home": true, "land": false}')
    # one reply per parse that may be asked again (see _parse_until_loaded)
    server.replies = [(200, {'choices': [{'message': {'content': reply}}]})] * 3
    params = ([f'remote_url:={server.url}', 'model:=molmo-7b'] if parser == 'remote_llm'
              else ['instruction_model:=' + str(tmp_path / 'absent')])
    namespace = f'/pt{uuid.uuid4().hex[:8]}'
    log = tmp_path / 'node.log'
    process = _start_node(namespace, log, 'backend:=classical',
                          f'instruction_parser:={parser.split("-")[0]}', *params)
    node = rclpy.create_node('llm_parser_node_test', namespace=namespace)
    try:
        response = _parse_until_loaded(node, process, log, PAPER_INSTRUCTION)
        if parser == 'remote_llm':
            assert response.error.code == ErrorCode.SUCCESS, response.error.message
            assert (list(response.targets), list(response.obstacles)) == (['building'],
                                                                          ['water'])
            assert (response.options.altitude_m, response.options.fly_around,
                    response.options.return_home, response.options.land) == (70.0, True, True,
                                                                             False)
            assert server.requests[-1][2]['messages'][1]['content'] == PAPER_INSTRUCTION
        else:
            assert response.error.code == ErrorCode.BACKEND_FAILURE
            assert 'instruction parser failed to load' in response.error.message
            image, _ = tile
            request = PointObjects.Request(image=image_to_msg(image), labels=['building'])
            codes, pointed = _until_loaded(node, process, log, request)
            assert codes[-1] == ErrorCode.SUCCESS and pointed.objects
            again = _parse_until_loaded(node, process, log, PAPER_INSTRUCTION)
            assert again.error.code == ErrorCode.BACKEND_FAILURE
    finally:
        node.destroy_node()
        _stop(process)
        server.close()


def test_what_the_backend_could_not_use_is_in_the_answer(node_under_test, tile, tmp_path):
    """The remote backend against test_remote.py's stand-in server (in place of a real VLM
    server) answers one point on the image and one beyond it: the object comes back, and the
    point it could not use is named in the answer's warnings instead of vanishing."""
    from test_remote import StandInServer, _chat
    server = StandInServer()
    server.replies = [(200, _chat('<points x1="10" y1="20" x2="150" y2="20">b</points>'))]
    namespace = f'/pt{uuid.uuid4().hex[:8]}'
    log = tmp_path / 'node.log'
    process = _start_node(namespace, log, 'backend:=remote', f'remote_url:={server.url}',
                          'model:=molmo-7b')
    node = rclpy.create_node('remote_backend_node_test', namespace=namespace)
    try:
        image, _ = tile
        request = PointObjects.Request(image=image_to_msg(image), labels=['building'])
        codes, response = _until_loaded(node, process, log, request)
        assert codes[-1] == ErrorCode.SUCCESS, response.error.message
        assert [(o.x, o.y) for o in response.objects] == [(SIZE * 0.1, SIZE * 0.2)]
        assert len(response.warnings) == 1
        assert response.warnings[0].startswith('remote: building: ignored part of the reply')
        assert 'point 2' in response.warnings[0]
    finally:
        node.destroy_node()
        _stop(process)
        server.close()


def test_image_roots_confine_what_the_node_reads(node_under_test, tile, tmp_path):
    """A node started with image_roots reads a tile inside them, and refuses one outside and a
    symlink inside that points out (realpath), with INVALID_INPUT, reading nothing. (A node of
    its own; node_under_test's rclpy session serves the client.)"""
    inside, outside = tmp_path / 'data', tmp_path / 'elsewhere'
    inside.mkdir()
    outside.mkdir()
    image, _truth = tile
    for folder in (inside, outside):
        cv2.imwrite(str(folder / 'tile.png'), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    (inside / 'link.png').symlink_to(outside / 'tile.png')
    namespace = f'/pt{uuid.uuid4().hex[:8]}'
    log = tmp_path / 'node.log'
    process = _start_node(namespace, log, 'backend:=classical', f'image_roots:=["{inside}"]')
    node = rclpy.create_node('image_roots_test', namespace=namespace)
    try:
        client = node.create_client(PointObjects, 'point_objects')
        assert client.wait_for_service(timeout_sec=20.0), log.read_text()
        answers = {}
        for name in ('tile.png', 'link.png', '../elsewhere/tile.png'):
            answers[name] = _point((node, {'point': client}, process, log), ['buildings'],
                                   path=inside / name)
        assert answers['tile.png'].error.code == ErrorCode.SUCCESS, answers['tile.png'].error
        for name in ('link.png', '../elsewhere/tile.png'):
            assert answers[name].error.code == ErrorCode.INVALID_INPUT, name
            assert 'outside the allowed image roots' in answers[name].error.message
    finally:
        node.destroy_node()
        _stop(process)


def test_areas_without_imagery_are_no_fly_obstacles(node_under_test, tile, tmp_path):
    """A GeoTIFF whose right quarter is transparent (alpha 0): the scene carries that area as a
    'no imagery' obstacle with its outline (the planners' grids block every obstacle region),
    and a warning says so; no target is pointed at inside it."""
    image, _truth = tile
    rgba = np.dstack([image, np.full(image.shape[:2], 255, np.uint8)])
    edge = SIZE * 3 // 4
    rgba[:, edge:, 3] = 0
    path = tmp_path / 'partial.tif'
    write_geotiff(path, rgba, UTM16N, photometric='RGB', alpha='YES')
    request = MissionRequest(mission_id=f'm{uuid.uuid4().hex[:6]}',
                             instruction=PAPER_INSTRUCTION, image_path=str(path))
    scene = _scene_for(node_under_test, request)
    assert scene.error.code == ErrorCode.SUCCESS, scene.error.message
    (unknown,) = [o for o in scene.obstacles if o.label == 'no imagery']
    xs = [p.x for p in unknown.region.points]
    ys = [p.y for p in unknown.region.points]
    assert (min(xs), max(xs)) == (pytest.approx(edge, abs=1.0), SIZE - 1)
    assert (min(ys), max(ys)) == (0.0, SIZE - 1)
    assert unknown.x > edge
    assert any('kept out of the route as "no imagery"' in w for w in scene.warnings)
    assert all(t.x < edge for t in scene.targets)
