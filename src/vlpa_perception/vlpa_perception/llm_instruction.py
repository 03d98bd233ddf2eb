"""Instruction parsing by a language model, behind the interface of :func:`parse_instruction`.

Off by default (the rule-based parser needs no weights). The model is asked for one strict JSON
object (:data:`SYSTEM_PROMPT`); the reply is validated, never trusted:

* labels go through the label vocabulary: unknown ones are listed in ``MissionSpec.ignored``
  (``strict_labels=True``: UNKNOWN_LABEL); no known target -> INSTRUCTION_NOT_UNDERSTOOD;
* a label both target and obstacle, or ``fly_around: false`` with an orbit radius ->
  CONTRADICTORY_INSTRUCTION; so does the model's own ``{"error": "contradictory"}``;
* a reply without one JSON object, or with fields of the wrong type -> BACKEND_FAILURE with the
  (truncated) raw reply in the message; lengths <= 0 -> INVALID_INPUT, as the rules parser does.

:class:`LlmInstructionParser` runs a transformers causal LM locally (loading shared with the
pointing backends); :class:`RemoteLlmInstructionParser` asks an OpenAI-compatible server.
"""
import json
import logging
import re

from .errors import PerceptionCode, PerceptionError
from .instruction import MissionSpec
from .labels import LABELS, canonical_label, lookup_label
from .loading import LoadOnce
from .pointing.hf import PretrainedLoading
from .pointing.remote import ChatEndpoint

_LOG = logging.getLogger(__name__)
REPLY_SHOWN_CHARS = 300

SYSTEM_PROMPT = (
    'You turn a drone mission instruction into one JSON object and nothing else. Keys:\n'
    '"targets": list of object classes to visit; "obstacles": list of object classes to avoid; '
    'classes are among: ' + ', '.join(LABELS) + ';\n'
    '"altitude_m": flight altitude in metres or null; "altitude_frame": "relative" or "amsl";\n'
    '"fly_around": true to orbit each target, false to fly over it; "orbit_radius_m": metres or '
    'null;\n"return_home": true or false; "land": true or false; "takeoff_altitude_m": metres or '
    'null.\nConvert feet to metres. If the instruction contradicts itself answer '
    '{"error": "contradictory", "reason": "..."}; if it asks for no mission answer '
    '{"error": "not_understood", "reason": "..."}.')

_KEYS = ('targets', 'obstacles', 'altitude_m', 'altitude_frame', 'fly_around', 'orbit_radius_m',
         'return_home', 'land', 'takeoff_altitude_m')
_FENCE_RE = re.compile(r'```(?:json)?\s*(.*?)```', re.DOTALL)


def _shown(reply: str) -> str:
    return reply if len(reply) <= REPLY_SHOWN_CHARS else reply[:REPLY_SHOWN_CHARS] + '...'


def _bad_reply(problem: str, reply: str) -> PerceptionError:
    return PerceptionError(PerceptionCode.BACKEND_FAILURE,
                           f'the model reply {problem}: {_shown(reply)!r}')


def extract_json_object(reply: str) -> dict:
    """The one JSON object of a reply (bare or in a ```json fence); BACKEND_FAILURE otherwise."""
    fenced = _FENCE_RE.search(reply)
    text = (fenced.group(1) if fenced else reply).strip()
    start = min((i for i in (text.find('{'), text.find('[')) if i >= 0), default=-1)
    if start < 0:
        raise _bad_reply('holds no JSON object', reply)
    try:
        value, end = json.JSONDecoder().raw_decode(text, start)
    except json.JSONDecodeError as exc:
        raise _bad_reply(f'is not valid JSON ({exc.msg} at char {exc.pos})', reply) from exc
    if not isinstance(value, dict):
        raise _bad_reply('is not a JSON object', reply)
    if text[end:].strip():
        _LOG.warning('text after the JSON object of the reply ignored: %r',
                     _shown(text[end:].strip()))
    return value


def _number(obj: dict, key: str, reply: str) -> float | None:
    value = obj.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _bad_reply(f'has a non-number {key}', reply)
    if value <= 0:
        raise PerceptionError(PerceptionCode.INVALID_INPUT,
                              f'{key.removesuffix("_m").replace("_", " ")} must be > 0 m')
    return float(value)


def _flag(obj: dict, key: str, reply: str) -> bool | None:
    value = obj.get(key)
    if value is not None and not isinstance(value, bool):
        raise _bad_reply(f'has a non-boolean {key}', reply)
    return value


def _labels(obj: dict, key: str, reply: str, strict: bool, spec: MissionSpec) -> list[str]:
    words = obj.get(key) or []
    if isinstance(words, str):
        words = [words]
    if not isinstance(words, list) or not all(isinstance(w, str) for w in words):
        raise _bad_reply(f'has a {key} that is not a list of strings', reply)
    role = key.rstrip('s')
    labels = []
    for word in words:
        label = canonical_label(word) if strict else lookup_label(word)
        if label is None:
            spec.ignored.append(word)
            continue
        if label not in labels:
            labels.append(label)
        spec.recognised.append(f'{role}: {label} (from "{word}")')
    return labels


def _contradiction(message: str, spec: MissionSpec) -> PerceptionError:
    understood = '; '.join(spec.recognised) or 'nothing'
    return PerceptionError(PerceptionCode.CONTRADICTORY_INSTRUCTION,
                           f'{message} (understood so far: {understood})')


def _model_error(obj: dict) -> None:
    kind, reason = obj['error'], obj.get('reason') or 'no reason given'
    if kind == 'contradictory':
        raise PerceptionError(PerceptionCode.CONTRADICTORY_INSTRUCTION,
                              f'the model finds the instruction contradictory: {reason}')
    raise PerceptionError(PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD,
                          f'the model did not understand the instruction ({kind}): {reason}')


def spec_from_reply(reply: str, default_altitude_m: float = 100.0,
                    default_orbit_radius_m: float = 30.0,
                    strict_labels: bool = False) -> MissionSpec:
    """Validate a model's JSON reply into a MissionSpec (errors as in the module docstring)."""
    obj = extract_json_object(reply)
    if 'error' in obj:
        _model_error(obj)
    spec = MissionSpec(targets=[], altitude_m=float(default_altitude_m),
                       orbit_radius_m=float(default_orbit_radius_m))
    spec.targets = _labels(obj, 'targets', reply, strict_labels, spec)
    spec.obstacles = _labels(obj, 'obstacles', reply, strict_labels, spec)
    altitude = _number(obj, 'altitude_m', reply)
    radius = _number(obj, 'orbit_radius_m', reply)
    spec.takeoff_altitude_m = _number(obj, 'takeoff_altitude_m', reply)
    frame = obj.get('altitude_frame') or 'relative'
    if frame not in ('relative', 'amsl'):
        raise _bad_reply(f'has altitude_frame {frame!r} (not relative or amsl)', reply)
    fly_around = _flag(obj, 'fly_around', reply)
    spec.land = bool(_flag(obj, 'land', reply))
    spec.return_home = bool(_flag(obj, 'return_home', reply)) or spec.land  # lands at home
    if altitude is not None:
        spec.altitude_m, spec.altitude_frame = altitude, frame
        spec.recognised.append(f'altitude {altitude:g} m {frame}')
    if radius is not None:
        if fly_around is False:
            raise _contradiction(f'an orbit radius of {radius:g} m with fly_around false', spec)
        spec.orbit_radius_m, fly_around = radius, True
        spec.recognised.append(f'orbit radius {radius:g} m')
    spec.fly_around = bool(fly_around)
    spec.recognised.append('fly around the targets' if spec.fly_around
                           else 'fly over the targets')
    if spec.takeoff_altitude_m is not None:
        spec.recognised.append(f'take-off altitude {spec.takeoff_altitude_m:g} m')
    if spec.return_home:
        spec.recognised.append('return home')
    if spec.land:
        spec.recognised.append('land at home')
    both = [label for label in spec.targets if label in spec.obstacles]
    if both:
        raise _contradiction(f'{", ".join(both)} asked for as both target and obstacle', spec)
    unexpected = sorted(set(obj) - set(_KEYS))
    if unexpected:
        _LOG.warning('reply keys ignored: %s', ', '.join(unexpected))
    if not spec.targets:
        unknown = ', '.join(repr(w) for w in spec.ignored) or 'none'
        raise PerceptionError(
            PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD,
            f'no target object class recognised in the model reply (unknown classes: {unknown}); '
            f'understood: {"; ".join(spec.recognised) or "nothing"}')
    return spec


class _ModelInstructionParser(LoadOnce):
    """Readiness, input checks and reply validation shared by the two model parsers."""

    name = 'llm_instruction'

    def __init__(self, strict_labels: bool = False, system_prompt: str = SYSTEM_PROMPT):
        super().__init__()
        self.strict_labels = bool(strict_labels)
        self.system_prompt = system_prompt

    def parse(self, text: str, default_altitude_m: float = 100.0,
              default_orbit_radius_m: float = 30.0) -> MissionSpec:
        """Parse ``text`` like :func:`parse_instruction`; NOT_READY before :meth:`load`."""
        if not isinstance(text, str):
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'instruction must be a str, got {type(text).__name__}')
        if not text.strip():
            raise PerceptionError(PerceptionCode.INSTRUCTION_NOT_UNDERSTOOD,
                                  'the instruction is empty')
        if not self._ready:
            raise PerceptionError(PerceptionCode.NOT_READY,
                                  f'{self.name}: not loaded yet (call load())')
        messages = [{'role': 'system', 'content': self.system_prompt},
                    {'role': 'user', 'content': text}]
        with self._lock:
            try:
                reply = self._reply(messages)
            except PerceptionError:
                raise
            except Exception as exc:
                raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                      f'{self.name}: {type(exc).__name__}: {exc}') from exc
        _LOG.debug('%s: reply %r', self.name, reply)
        return spec_from_reply(reply, default_altitude_m, default_orbit_radius_m,
                               self.strict_labels)

    def _load(self) -> None:
        raise NotImplementedError

    def _reply(self, messages: list[dict]) -> str:
        raise NotImplementedError


class LlmInstructionParser(PretrainedLoading, _ModelInstructionParser):
    """A transformers causal LM (``AutoModelForCausalLM``) prompted for the JSON mission.

    Loading parameters as the transformers pointing backends (:class:`PretrainedLoading`);
    ``model_path`` is required. The tokenizer's chat template is used when it has one, else a
    plain "system text / Instruction: ... / JSON:" prompt. Decoding is greedy;
    ``generation_kwargs`` go to ``generate`` as they are.
    """

    name = 'llm_instruction'

    def __init__(self, model_path: str, device: str = 'cpu', dtype: str = 'auto',
                 load_in_4bit: bool = False, allow_download: bool = False,
                 trust_remote_code: bool = False, max_new_tokens: int = 256,
                 generation_kwargs: dict | None = None, **kwargs):
        _ModelInstructionParser.__init__(self, **kwargs)
        self._init_loading(model_path, device, dtype, load_in_4bit, allow_download,
                           trust_remote_code)
        self.max_new_tokens = int(max_new_tokens)
        self.generation_kwargs = dict(generation_kwargs or {})
        self.model = None
        self.tokenizer = None

    def _load(self) -> None:
        from transformers import AutoModelForCausalLM, AutoTokenizer
        try:
            self.tokenizer = AutoTokenizer.from_pretrained(
                self.model_path, local_files_only=self.local_files_only,
                trust_remote_code=self.trust_remote_code)
        except OSError as exc:
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.name}: no tokenizer at {self.model_path}: {exc}'
                                  ) from exc
        self.model = self._from_pretrained(AutoModelForCausalLM)

    def prompt_ids(self, messages: list[dict]):
        """The prompt as a 1xN tensor of token ids, on the model's device."""
        if getattr(self.tokenizer, 'chat_template', None):
            text = self.tokenizer.apply_chat_template(messages, add_generation_prompt=True,
                                                      tokenize=False)
        else:
            text = f'{messages[0]["content"]}\nInstruction: {messages[1]["content"]}\nJSON:'
        ids = self.tokenizer(text, return_tensors='pt', add_special_tokens=False)['input_ids']
        return ids.to(self.model.device)

    def _reply(self, messages: list[dict]) -> str:
        import torch
        input_ids = self.prompt_ids(messages)
        pad = self.tokenizer.pad_token_id
        kwargs = {'max_new_tokens': self.max_new_tokens, 'do_sample': False,
                  'pad_token_id': self.tokenizer.eos_token_id if pad is None else pad,
                  **self.generation_kwargs}
        with torch.inference_mode():
            output = self.model.generate(input_ids=input_ids,
                                         attention_mask=torch.ones_like(input_ids), **kwargs)
        return self.tokenizer.decode(output[0, input_ids.shape[1]:], skip_special_tokens=True)


class RemoteLlmInstructionParser(_ModelInstructionParser):
    """The JSON mission from a chat model behind an OpenAI-compatible server.

    Connection parameters as :class:`ChatEndpoint` (timeouts, retries, API key); ``load()``
    checks that the server serves ``model`` unless ``check_on_load`` is false. ``json_mode``
    asks the server for ``response_format: json_object`` (vLLM and OpenAI support it).
    """

    name = 'remote_llm_instruction'

    def __init__(self, base_url: str, model: str, timeout_s: float = 60.0, retries: int = 2,
                 backoff_s: float = 1.0, api_key: str | None = None,
                 api_key_env: str = 'VLPA_REMOTE_API_KEY', max_tokens: int = 256,
                 check_on_load: bool = True, json_mode: bool = False, **kwargs):
        super().__init__(**kwargs)
        self.endpoint = ChatEndpoint(base_url, model, timeout_s, retries, backoff_s, api_key,
                                     api_key_env)
        self.max_tokens = int(max_tokens)
        self.check_on_load = bool(check_on_load)
        self.json_mode = bool(json_mode)

    def _load(self) -> None:
        if self.check_on_load:
            self.endpoint.check_model()

    def _reply(self, messages: list[dict]) -> str:
        options = {'response_format': {'type': 'json_object'}} if self.json_mode else {}
        return self.endpoint.chat(messages, self.max_tokens, **options)


def make_instruction_parser(kind: str, **params):
    """``'llm'`` -> :class:`LlmInstructionParser`, ``'remote_llm'`` ->
    :class:`RemoteLlmInstructionParser` (``params`` go to the constructor); INVALID_INPUT else."""
    classes = {'llm': LlmInstructionParser, 'remote_llm': RemoteLlmInstructionParser}
    if kind not in classes:
        raise PerceptionError(PerceptionCode.INVALID_INPUT,
                              f'instruction parser must be rules, llm or remote_llm, '
                              f'got {kind!r}')
    return classes[kind](**params)
