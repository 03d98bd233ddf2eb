"""Transformers backends end to end on tiny randomly initialised checkpoints built here.

Each test saves a tiny Qwen2.5-VL / Qwen3-VL checkpoint (byte-level BPE tokenizer with the
model's special tokens, PIL image processor, a video processor config that cannot be built
without torchvision) and loads it through the backend's real loading code with HF_HUB_OFFLINE=1.
Random weights produce gibberish, so a LogitsProcessor forces a known reply; the test checks
that generate -> decode -> parse -> pixels gives the expected points.
"""
import json
import threading
import time

import numpy as np
import pytest

torch = pytest.importorskip('torch')
transformers = pytest.importorskip('transformers')
pytest.importorskip('PIL')

from vlpa_perception.errors import PerceptionCode, PerceptionError  # noqa: E402
from vlpa_perception.pointing import make_backend  # noqa: E402

SPECIAL = ['<|endoftext|>', '<|im_start|>', '<|im_end|>', '<|vision_start|>', '<|vision_end|>',
           '<|image_pad|>', '<|video_pad|>']
CHAT_TEMPLATE = (
    "{% for m in messages %}<|im_start|>{{ m['role'] }}\n{% for c in m['content'] %}"
    "{% if c['type'] == 'image' %}<|vision_start|><|image_pad|><|vision_end|>"
    "{% else %}{{ c['text'] }}{% endif %}{% endfor %}<|im_end|>\n{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}")
CORPUS = ['```json [{"point_2d": [12, 34], "label": "building"}, {"bbox_2d": [1, 2, 3, 4]}] ```',
          '<points x1="12.5" y1="40" x2="3" y2="4" alt="buildings">buildings</points>',
          '<points coords="1 1 250 500">lakes</points> There are none.',
          'Point to all buildings lakes and ponds in this satellite image. user assistant']


class ForceReply(transformers.LogitsProcessor):
    """Forces the tokens of a fixed reply, then end-of-sequence."""

    def __init__(self, token_ids, prompt_length):
        self.token_ids = token_ids
        self.prompt_length = prompt_length

    def __call__(self, input_ids, scores):
        step = input_ids.shape[1] - self.prompt_length
        forced = torch.full_like(scores, float('-inf'))
        forced[:, self.token_ids[min(step, len(self.token_ids) - 1)]] = 0.0
        return forced


def _tokenizer():
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=600, special_tokens=SPECIAL,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tok.train_from_iterator(CORPUS, trainer)
    fast = transformers.PreTrainedTokenizerFast(tokenizer_object=tok, eos_token='<|im_end|>',
                                                pad_token='<|endoftext|>')
    fast.chat_template = CHAT_TEMPLATE
    return fast


def _save_tiny_qwen(folder, family):
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import (
        Qwen2VLImageProcessorPil)
    from vlpa_perception.pointing.hf import processor_without_video
    torch.manual_seed(0)
    tokenizer = _tokenizer()
    ids = {t: tokenizer.convert_tokens_to_ids(t) for t in SPECIAL}
    text = dict(vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64,
                num_hidden_layers=1, num_attention_heads=2, num_key_value_heads=1,
                max_position_embeddings=1024, bos_token_id=ids['<|endoftext|>'],
                eos_token_id=ids['<|im_end|>'], pad_token_id=ids['<|endoftext|>'])
    tokens = dict(image_token_id=ids['<|image_pad|>'], video_token_id=ids['<|video_pad|>'],
                  vision_start_token_id=ids['<|vision_start|>'])
    if family == 'qwen2.5':
        text['rope_scaling'] = {'type': 'mrope', 'mrope_section': [2, 3, 3]}
        vision = dict(depth=1, hidden_size=32, intermediate_size=64, num_heads=2,
                      out_hidden_size=32, patch_size=14, spatial_merge_size=2,
                      temporal_patch_size=2, window_size=56, fullatt_block_indexes=[0])
        config = transformers.Qwen2_5_VLConfig(text_config=text, vision_config=vision, **tokens)
        model = transformers.Qwen2_5_VLForConditionalGeneration(config)
        processor_class, patch = transformers.Qwen2_5_VLProcessor, 14
    else:
        text.update(head_dim=16, rope_scaling={'rope_type': 'default',
                                               'mrope_section': [2, 3, 3]})
        vision = dict(depth=1, hidden_size=32, intermediate_size=64, num_heads=2,
                      out_hidden_size=32, patch_size=16, spatial_merge_size=2,
                      temporal_patch_size=2, num_position_embeddings=64,
                      deepstack_visual_indexes=[0])
        config = transformers.Qwen3VLConfig(text_config=text, vision_config=vision, **tokens)
        model = transformers.Qwen3VLForConditionalGeneration(config)
        processor_class, patch = transformers.Qwen3VLProcessor, 16
    image_processor = Qwen2VLImageProcessorPil(min_pixels=(2 * patch) ** 2 * 4,
                                               max_pixels=(2 * patch) ** 2 * 16,
                                               patch_size=patch)
    processor = processor_without_video(processor_class)(
        image_processor=image_processor, tokenizer=tokenizer, chat_template=CHAT_TEMPLATE)
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    # A real checkpoint ships a video processor; without torchvision AutoProcessor cannot build
    # it, which sends loading down the image-only fallback.
    (folder / 'video_preprocessor_config.json').write_text(json.dumps(
        {'video_processor_type': 'Qwen2VLVideoProcessor'}))
    return tokenizer


@pytest.fixture(scope='module', params=['qwen2.5', 'qwen3'])
def tiny_qwen(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(request.param.replace('.', '_'))
    tokenizer = _save_tiny_qwen(folder, request.param)
    return request.param, folder, tokenizer


def _forced(backend, tokenizer, reply):
    """Make the backend's generate emit `reply` in every row (a LogitsProcessor told the
    prompt length, one for the left-padded batch)."""
    answer = tokenizer.encode(reply, add_special_tokens=False) + [tokenizer.eos_token_id]
    original = type(backend)._generate

    def generate(inputs):
        processor = ForceReply(answer, inputs['input_ids'].shape[1])
        backend.generation_kwargs['logits_processor'] = transformers.LogitsProcessorList(
            [processor])
        return original(backend, inputs)
    backend._generate = generate


def test_qwen_vl_backend_generate_decode_parse(tiny_qwen, monkeypatch):
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    family, folder, tokenizer = tiny_qwen
    backend = make_backend('qwen_vl', model_path=str(folder), max_new_tokens=64,
                           dtype='float32')
    with pytest.raises(PerceptionError) as info:
        backend.point(np.zeros((64, 96, 3), np.uint8), ['building'])
    assert info.value.code == PerceptionCode.NOT_READY
    backend.load()
    assert backend.ready and backend.relative_coords == (family == 'qwen3')
    assert getattr(backend.processor, 'image_only', False)
    reply = '```json [{"point_2d": [12, 34], "label": "building"}, {"bbox_2d": [1, 2, 3, 4]}] ```'
    _forced(backend, tokenizer, reply)
    image = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    found = backend.point(image, ['houses'])
    if family == 'qwen3':
        sx, sy = 96 / 1000, 64 / 1000
    else:
        grid = backend.processor(images=[image], text=['x<|image_pad|>'],
                                 return_tensors='pt')['image_grid_thw'][0].tolist()
        sx, sy = 96 / (grid[2] * 14), 64 / (grid[1] * 14)
    assert [o.label for o in found] == ['building', 'building']
    assert (found[0].x, found[0].y) == pytest.approx((12 * sx, 34 * sy))
    assert (found[1].x, found[1].y) == pytest.approx((2 * sx, 3 * sy))
    assert found[0].region is None and found[1].region.shape == (4, 2)


@pytest.mark.parametrize('tiny_qwen', ['qwen2.5'], indirect=True)
def test_molmo_backend_generate_decode_parse_on_a_native_checkpoint(tiny_qwen, monkeypatch):
    """The molmo backend's native path (AutoModelForImageTextToText, chat template, generate,
    Molmo parser) on a tiny Qwen-VL checkpoint: Molmo2's own image processor needs torchvision,
    which cannot be installed here."""
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    _, folder, tokenizer = tiny_qwen
    backend = make_backend('molmo', model_path=str(folder), max_new_tokens=64)
    backend.load()
    image = np.zeros((64, 96, 3), np.uint8)
    _forced(backend, tokenizer,
            '<points x1="12.5" y1="40" x2="3" y2="4" alt="buildings">buildings</points>')
    found = backend.point(image, ['building'])
    assert [(o.x, o.y) for o in found] == [(12.0, 25.6), (2.88, 2.56)]
    _forced(backend, tokenizer, '<points coords="1 1 250 500">lakes</points>')
    found = backend.point(image, ['pond'])
    assert [(o.label, o.x, o.y) for o in found] == [('water', 24.0, 32.0)]
    _forced(backend, tokenizer, 'There are none.')
    assert backend.point(image, ['building']) == []


def test_missing_checkpoint_offline_is_backend_failure(tmp_path, monkeypatch):
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    for name in ('qwen_vl', 'molmo'):
        backend = make_backend(name, model_path=str(tmp_path / 'absent'), allow_download=True)
        assert backend.local_files_only
        with pytest.raises(PerceptionError) as info:
            backend.load()
        assert info.value.code == PerceptionCode.BACKEND_FAILURE
        assert not backend.ready


def test_bad_parameters():
    with pytest.raises(PerceptionError) as info:
        make_backend('qwen_vl', model_path='x', dtype='float8')
    assert info.value.code == PerceptionCode.INVALID_INPUT
    with pytest.raises(PerceptionError) as info:
        make_backend('qwen_vl', model_path='x', output='mask')
    assert info.value.code == PerceptionCode.INVALID_INPUT


def _images(count, shape=(64, 96, 3)):
    rng = np.random.default_rng(7)
    return [rng.integers(0, 255, shape, dtype=np.uint8) for _ in range(count)]


def test_a_batch_replies_as_its_prompts_alone(tiny_qwen, monkeypatch):
    """Left-padded batches give each row the reply it gets alone: random weights, nothing
    forced, greedy; windows of two sizes so that their prompts differ in length. The weights
    are scaled up 5x, since at their initial scale every input gets the same reply (and
    right padding, or rows out of order, would then go unseen)."""
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    _, folder, _ = tiny_qwen
    alone = make_backend('qwen_vl', model_path=str(folder), max_new_tokens=12, batch_size=1)
    batched = make_backend('qwen_vl', model_path=str(folder), max_new_tokens=12, batch_size=8)
    for backend in (alone, batched):
        backend.load()
        with torch.no_grad():
            for weights in backend.model.parameters():
                weights.mul_(5.0)
    requests = [(image, alone.prompt_for(label)) for image in
                _images(2) + _images(1, (96, 64, 3)) for label in ('building', 'water')]
    one_by_one = [alone._generate_batch([request])[0] for request in requests]
    together = batched._generate_batch(requests)
    assert len({r.text for r in one_by_one}) >= 4  # rows differ: order and padding show
    assert together == one_by_one


def test_windows_in_flight_share_batches(tiny_qwen, monkeypatch):
    """Four windows pointed at from four threads: the first runs alone, the other three,
    queued while it generates, run as one batch; each gets its own points."""
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    family, folder, tokenizer = tiny_qwen
    backend = make_backend('qwen_vl', model_path=str(folder), max_new_tokens=64, batch_size=8)
    backend.load()
    _forced(backend, tokenizer, '[{"point_2d": [500, 500]}]' if family == 'qwen3' else
            '[{"point_2d": [14, 14]}]')
    forced = backend._generate
    calls = []
    first = threading.Event()

    def generate(inputs):
        if not first.is_set():  # hold the first batch until the other windows are queued
            first.set()
            deadline = time.monotonic() + 30
            while backend.batcher.queued < 3 and time.monotonic() < deadline:
                time.sleep(0.01)
        calls.append(inputs['input_ids'].shape[0])
        return forced(inputs)
    backend._generate = generate
    results = [None] * 4
    images = _images(4)

    def point(k):
        results[k] = backend.point(images[k], ['building'])
    threads = [threading.Thread(target=point, args=(k,)) for k in range(4)]
    threads[0].start()
    assert first.wait(30)
    for thread in threads[1:]:
        thread.start()
    for thread in threads:
        thread.join(60)
    assert calls == [1, 3]  # two generate calls, the largest of three rows
    assert all(len(found) == 1 and found[0].label == 'building' for found in results)


def test_bad_batch_size():
    for size in (0, -1, 2.5):
        with pytest.raises(PerceptionError) as info:
            make_backend('qwen_vl', model_path='x', batch_size=size)
        assert info.value.code == PerceptionCode.INVALID_INPUT
