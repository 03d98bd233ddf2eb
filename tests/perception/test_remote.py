"""Remote backend against a local HTTP server that stands in for a real OpenAI-compatible VLM
server (e.g. vLLM serving Molmo): it speaks the chat-completions format with canned replies."""
import base64
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import json
import threading
import time

import cv2
import numpy as np
import pytest

from vlpa_perception.area import ArraySource, merge_windows, window_tasks
from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.pointing import make_backend
from vlpa_perception.scheduler import FairScheduler, Job
from vlpa_perception.synthetic import make_tile


class _QuietServer(ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        pass  # a client that timed out and hung up is what the timeout test wants


class StandInServer:
    """Stand-in for a real server: records requests, replies from a queue of (status, body)."""

    def __init__(self):
        self.requests = []
        self.replies = []
        self.default = (500, {'error': 'x'})   # the reply once `replies` is empty
        self.delay_s = 0.0
        self.in_flight = self.most_in_flight = 0
        lock = threading.Lock()
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def _send(self, status, body):
                data = body if isinstance(body, bytes) else json.dumps(body).encode()
                self.send_response(status)
                self.send_header('Content-Type', 'application/json')
                self.send_header('Content-Length', str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def do_GET(self):
                owner.requests.append(('GET', self.path, None, dict(self.headers)))
                models = [{'id': 'molmo-7b', 'object': 'model'}]
                self._send(200, {'object': 'list', 'data': models})

            def do_POST(self):
                length = int(self.headers['Content-Length'])
                body = json.loads(self.rfile.read(length))
                owner.requests.append(('POST', self.path, body, dict(self.headers)))
                with lock:
                    owner.in_flight += 1
                    owner.most_in_flight = max(owner.most_in_flight, owner.in_flight)
                time.sleep(owner.delay_s)
                status, reply = owner.replies.pop(0) if owner.replies else owner.default
                with lock:
                    owner.in_flight -= 1
                self._send(status, reply)

        self.httpd = _QuietServer(('127.0.0.1', 0), Handler)
        self.url = f'http://127.0.0.1:{self.httpd.server_address[1]}/v1'
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def _chat(text):
    return {'id': 'c1', 'object': 'chat.completion', 'model': 'molmo-7b',
            'choices': [{'index': 0, 'finish_reason': 'stop',
                         'message': {'role': 'assistant', 'content': text}}]}


@pytest.fixture
def server():
    stand_in = StandInServer()
    yield stand_in
    stand_in.close()


def _backend(server, **params):
    backend = make_backend('remote', base_url=server.url, model='molmo-7b', backoff_s=0.01,
                           api_key='secret-token', **params)
    backend.load()
    return backend


def test_molmo_reply_through_the_openai_chat_format(server):
    image, _ = make_tile(seed=2, size=256)
    server.replies = [(200, _chat('<points x1="10" y1="20" x2="50" y2="50" alt="b">b</points>')),
                      (200, _chat('There are none.'))]
    found = _backend(server).point(image, ['houses', 'lake'])
    assert [(o.label, o.x, o.y) for o in found] == [
        ('building', 25.6, 51.2), ('building', 128.0, 128.0)]
    method, path, body, headers = server.requests[1]
    assert (method, path) == ('POST', '/v1/chat/completions')
    assert headers['Authorization'] == 'Bearer secret-token'
    assert body['model'] == 'molmo-7b'
    content = body['messages'][0]['content']
    assert 'buildings' in content[0]['text']
    url = content[1]['image_url']['url']
    assert url.startswith('data:image/png;base64,')
    sent = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(',', 1)[1]), np.uint8),
                        cv2.IMREAD_COLOR)
    assert np.array_equal(cv2.cvtColor(sent, cv2.COLOR_BGR2RGB), image)
    assert 'lakes' in server.requests[2][2]['messages'][0]['content'][0]['text']


def test_a_reply_part_that_is_no_point_on_the_image_is_noted(server):
    image, _ = make_tile(seed=2, size=256)
    server.replies = [(200, _chat('<points x1="10" y1="20" x2="abc" y2="50">b</points>'))]
    notes = []
    found = _backend(server).point(image, ['building'], notes)
    assert [(o.x, o.y) for o in found] == [(25.6, 51.2)]
    assert len(notes) == 1 and notes[0].startswith('remote: building: ignored part of the reply')


def test_qwen3_reply_format(server):
    image, _ = make_tile(seed=2, size=256)
    server.replies = [(200, _chat('```json\n[{"point_2d": [500, 250], "label": "house"}]\n```'))]
    found = _backend(server, reply_format='qwen3').point(image, ['building'])
    assert [(o.x, o.y) for o in found] == [(128.0, 64.0)]


def test_transient_errors_are_retried(server):
    image, _ = make_tile(seed=2, size=256)
    server.replies = [(503, {'error': 'loading'}), (429, {'error': 'busy'}),
                      (200, _chat('<point x="50" y="50">b</point>'))]
    found = _backend(server, retries=2).point(image, ['building'])
    assert len(found) == 1 and len(server.requests) == 4


def test_client_error_fails_at_once_with_the_server_message(server):
    image, _ = make_tile(seed=2, size=256)
    server.replies = [(400, {'error': 'image too large'})]
    with pytest.raises(PerceptionError) as info:
        _backend(server, retries=3).point(image, ['building'])
    assert info.value.code == PerceptionCode.BACKEND_FAILURE
    assert '400' in info.value.message and 'image too large' in info.value.message
    assert len(server.requests) == 2


def test_timeout_after_retries(server):
    image, _ = make_tile(seed=2, size=256)
    server.delay_s = 0.5
    with pytest.raises(PerceptionError) as info:
        _backend(server, retries=1, timeout_s=0.1).point(image, ['building'])
    assert info.value.code == PerceptionCode.TIMEOUT


def test_not_a_chat_completion_and_not_json(server):
    image, _ = make_tile(seed=2, size=256)
    backend = _backend(server, retries=0)
    server.replies = [(200, {'unexpected': True})]
    with pytest.raises(PerceptionError) as info:
        backend.point(image, ['building'])
    assert info.value.code == PerceptionCode.BACKEND_FAILURE
    server.replies = [(200, b'<html>oops</html>')]
    with pytest.raises(PerceptionError) as info:
        backend.point(image, ['building'])
    assert 'not JSON' in info.value.message


def test_load_checks_the_model_is_served(server):
    backend = make_backend('remote', base_url=server.url, model='qwen-vl')
    with pytest.raises(PerceptionError) as info:
        backend.load()
    assert info.value.code == PerceptionCode.BACKEND_FAILURE and 'molmo-7b' in info.value.message
    assert not backend.ready


def test_unreachable_server_and_bad_parameters():
    backend = make_backend('remote', base_url='http://127.0.0.1:9/v1', model='m', retries=0)
    with pytest.raises(PerceptionError) as info:
        backend.load()
    assert info.value.code == PerceptionCode.BACKEND_FAILURE
    for bad in (dict(base_url='ftp://x', model='m'),
                dict(base_url='http://x', model='m', reply_format='yaml')):
        with pytest.raises(PerceptionError) as info:
            make_backend('remote', **bad)
        assert info.value.code == PerceptionCode.INVALID_INPUT


def test_window_workers_keep_that_many_requests_in_flight(server):
    """The pointing node's scheduler with 4 workers over an area of 16 windows: the server has
    4 requests at once, never more, and the merged objects are those of one window at a time.
    (A stand-in server: no VLM server can run on these machines.)"""
    image, _ = make_tile(seed=3, size=1024)
    backend = _backend(server)
    server.default = (200, _chat('<point x="50" y="50">b</point>'))   # each window's centre
    notes = []
    tasks = window_tasks(backend, ArraySource(image), ['building'], frozenset(), None, notes,
                         256, 0)
    assert len(tasks) == 16
    one_at_a_time = merge_windows([task() for task in tasks], frozenset())
    assert server.most_in_flight == 1
    server.delay_s, server.most_in_flight = 0.2, 0
    scheduler, outcome = FairScheduler(workers=4), []
    scheduler.submit(Job(lambda: tasks, lambda results: merge_windows(results, frozenset()),
                         lambda merged, error: outcome.append((merged, error))))
    deadline = time.monotonic() + 30.0
    while not outcome and time.monotonic() < deadline:
        time.sleep(0.05)
    scheduler.close()
    [(merged, error)] = outcome
    assert error is None
    assert server.most_in_flight == 4
    assert sorted((o.x, o.y) for o in merged) == sorted((o.x, o.y) for o in one_at_a_time)
    assert len(merged) == 16
