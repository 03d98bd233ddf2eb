"""Pointing through an OpenAI-compatible chat endpoint (e.g. vLLM serving Molmo or Qwen-VL).

The tile goes as a base64 PNG data URL in one user message with the prompt; the reply text is
parsed with the Molmo or Qwen parser (``reply_format``). Standard library only (urllib).
Transient failures (connection errors, timeouts, HTTP 429 and 5xx) are retried ``retries`` times
with exponential back-off; other HTTP errors fail at once. All failures are PerceptionErrors:
TIMEOUT when every try timed out, BACKEND_FAILURE otherwise, with the server's message.
"""
import base64
import json
import logging
import os
import socket
import time
import urllib.error
import urllib.request

import cv2
import numpy as np

from ..errors import PerceptionCode, PerceptionError
from ..labels import LABELS
from .base import PointedObject, PointingBackend
from .parsers import parse_molmo_points, parse_qwen_points

_LOG = logging.getLogger(__name__)
_REPLY_FORMATS = ('molmo', 'qwen2.5', 'qwen3')
_DEFAULT_PROMPTS = {
    'molmo': 'Point to all {noun} in this satellite image.',
    'qwen2.5': ('Locate every one of the {noun} in the image and output their point coordinates '
                'in JSON format as [{{"point_2d": [x, y], "label": "{noun}"}}].'),
    'qwen3': ('Locate every one of the {noun} in the image and output their point coordinates '
              'in JSON format as [{{"point_2d": [x, y], "label": "{noun}"}}].'),
}


class ChatEndpoint:
    """A client of an OpenAI-compatible server: ``{base_url}/models`` and ``/chat/completions``.

    ``api_key`` (or the environment variable named by ``api_key_env``) is sent as a bearer token
    and never logged. Shared by the remote pointing backend and the remote instruction parser.
    """

    def __init__(self, base_url: str, model: str, timeout_s: float = 60.0, retries: int = 2,
                 backoff_s: float = 1.0, api_key: str | None = None,
                 api_key_env: str = 'VLPA_REMOTE_API_KEY'):
        if not base_url.startswith(('http://', 'https://')):
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'base_url must be http(s)://..., got {base_url!r}')
        self.base_url = base_url.rstrip('/')
        self.model = model
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.backoff_s = float(backoff_s)
        self._api_key = api_key or os.environ.get(api_key_env)

    def check_model(self) -> None:
        """BACKEND_FAILURE unless the server lists ``model`` among the models it serves."""
        models = self.request('GET', '/models', None)
        names = [m.get('id') for m in models.get('data', []) if isinstance(m, dict)]
        if self.model not in names:
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.base_url} does not serve {self.model!r} '
                                  f'(it serves {names})')

    def chat(self, messages: list[dict], max_tokens: int, **options) -> str:
        """The text of the first choice of a greedy chat completion of ``messages``.

        ``options`` are added to the request body as they are (e.g. ``response_format``).
        """
        body = {'model': self.model, 'max_tokens': int(max_tokens), 'temperature': 0.0,
                'messages': messages, **options}
        return _reply_text(self.request('POST', '/chat/completions', body))

    def request(self, method: str, path: str, body: dict | None) -> dict:
        """One JSON request with the retries described in the module; the decoded answer."""
        headers = {'Content-Type': 'application/json'}
        if self._api_key:
            headers['Authorization'] = f'Bearer {self._api_key}'
        data = json.dumps(body).encode('utf-8') if body is not None else None
        last_error, timeouts = '', 0
        for attempt in range(self.retries + 1):
            if attempt:
                time.sleep(self.backoff_s * 2 ** (attempt - 1))
            request = urllib.request.Request(self.base_url + path, data=data, headers=headers,
                                             method=method)
            try:
                with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                    return json.loads(response.read().decode('utf-8'))
            except urllib.error.HTTPError as exc:
                detail = exc.read().decode('utf-8', 'replace')[:300]
                last_error = f'HTTP {exc.code} from {self.base_url}{path}: {detail}'
                if exc.code != 429 and exc.code < 500:
                    break
            except (TimeoutError, socket.timeout) as exc:
                timeouts += 1
                last_error = (f'no answer from {self.base_url}{path} '
                              f'in {self.timeout_s:g} s ({exc})')
            except urllib.error.URLError as exc:
                if isinstance(exc.reason, (TimeoutError, socket.timeout)):
                    timeouts += 1
                last_error = f'cannot reach {self.base_url}{path}: {exc.reason}'
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                last_error = f'{self.base_url}{path} answered something that is not JSON: {exc}'
                break
            _LOG.warning('remote %s: try %d/%d failed: %s', self.model, attempt + 1,
                         self.retries + 1, last_error)
        code = (PerceptionCode.TIMEOUT if timeouts == self.retries + 1
                else PerceptionCode.BACKEND_FAILURE)
        raise PerceptionError(code, last_error)


class RemoteBackend(PointingBackend):
    """Open-vocabulary pointing by a remote VLM behind ``{base_url}/chat/completions``.

    The connection parameters are those of :class:`ChatEndpoint`. ``qwen2.5`` replies are in
    pixels of the image as sent, ``qwen3`` in 0..1000.
    """

    name = 'remote'

    def __init__(self, base_url: str, model: str, reply_format: str = 'molmo',
                 prompt_template: str | None = None, timeout_s: float = 60.0, retries: int = 2,
                 backoff_s: float = 1.0, api_key: str | None = None,
                 api_key_env: str = 'VLPA_REMOTE_API_KEY', max_tokens: int = 1024,
                 check_on_load: bool = True, **kwargs):
        super().__init__(**kwargs)
        if reply_format not in _REPLY_FORMATS:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'reply_format must be one of {_REPLY_FORMATS}')
        self.endpoint = ChatEndpoint(base_url, model, timeout_s, retries, backoff_s, api_key,
                                     api_key_env)
        self.model = model
        self.reply_format = reply_format
        self.prompt_template = prompt_template or _DEFAULT_PROMPTS[reply_format]
        self.max_tokens = int(max_tokens)
        self.check_on_load = check_on_load

    def _load(self) -> None:
        if self.check_on_load:
            self.endpoint.check_model()

    def _point(self, image_rgb: np.ndarray, labels: list[str], unused: list[str],
               metres_per_px: float | None) -> list[PointedObject]:
        ok, png = cv2.imencode('.png', cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise PerceptionError(PerceptionCode.BAD_IMAGE, 'image could not be PNG-encoded')
        url = 'data:image/png;base64,' + base64.b64encode(png.tobytes()).decode('ascii')
        height, width = image_rgb.shape[:2]
        found = []
        for label in labels:
            prompt = self.prompt_template.format(noun=LABELS[label].prompt_noun)
            text = self.endpoint.chat([{'role': 'user', 'content': [
                {'type': 'text', 'text': prompt},
                {'type': 'image_url', 'image_url': {'url': url}}]}], self.max_tokens)
            if self.reply_format == 'molmo':
                parsed = parse_molmo_points(text, width, height)
            else:
                space = (1000.0, 1000.0) if self.reply_format == 'qwen3' else (width, height)
                parsed = parse_qwen_points(text, width, height, space)
            for reason in parsed.rejected:
                unused.append(f'{label}: ignored part of the reply: {reason}')
            found += [PointedObject(label, p.x, p.y, 1.0) for p in parsed.points]
        return found


def _reply_text(reply: dict) -> str:
    try:
        content = reply['choices'][0]['message']['content']
    except (KeyError, IndexError, TypeError) as exc:
        raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                              f'reply is not an OpenAI chat completion: {str(reply)[:200]}'
                              ) from exc
    if isinstance(content, list):
        content = ''.join(part.get('text', '') for part in content if isinstance(part, dict))
    if not isinstance(content, str):
        raise PerceptionError(PerceptionCode.BACKEND_FAILURE, 'reply content is not text')
    return content
