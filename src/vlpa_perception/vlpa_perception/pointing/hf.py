"""Shared loading for the transformers (Hugging Face) backends, and generation for the VLMs.

Weights load once in ``load()``, from a local folder or the local Hugging Face cache; nothing is
downloaded unless ``allow_download=True`` and ``HF_HUB_OFFLINE`` is not set. ``device`` is a
torch device ('cpu', 'cuda', 'cuda:1'); ``dtype`` 'auto', 'float32', 'float16' or 'bfloat16';
``load_in_4bit`` quantises linear layers to NF4 with bitsandbytes (placed by ``device_map``).
``generation_kwargs`` go to ``generate`` as they are (e.g. ``num_beams``, ``logits_processor``).
A VLM generates the prompts of the windows in flight together, ``batch_size`` at most
(vlpa_perception.pointing.batching), left-padded so that every row's reply starts at one column.
"""
import importlib.util
import json
import logging
import os
from pathlib import Path
import time
from typing import NamedTuple

import numpy as np

from ..errors import PerceptionCode, PerceptionError
from ..labels import LABELS
from .base import PointingBackend
from .batching import Batcher

_LOG = logging.getLogger(__name__)
_DTYPES = ('auto', 'float32', 'float16', 'bfloat16')


def hub_offline() -> bool:
    """True when the environment forbids Hugging Face Hub access."""
    return os.environ.get('HF_HUB_OFFLINE', '').lower() in ('1', 'true', 'yes', 'on')


def processor_without_video(processor_class):
    """A subclass of a VLM processor that is built without its video processor.

    Video processors need torchvision; images alone do not. The processor's sub-processors are
    read from its ``__init__`` signature, so the subclass simply leaves ``video_processor`` out.
    """
    class ImageOnlyProcessor(processor_class):
        image_only = True

        def __init__(self, image_processor=None, tokenizer=None, chat_template=None, **kwargs):
            super().__init__(image_processor=image_processor, tokenizer=tokenizer,
                             video_processor=None, chat_template=chat_template, **kwargs)

    # Saved configs name the real class, so a full environment loads the full processor.
    ImageOnlyProcessor.__name__ = processor_class.__name__
    ImageOnlyProcessor.__qualname__ = processor_class.__qualname__
    return ImageOnlyProcessor


class PretrainedLoading:
    """The loading parameters and ``from_pretrained`` call shared by every transformers model.

    Used by the pointing backends below and by the LLM instruction parser. ``name`` names the
    user in the log and in error messages; ``model_path`` is a local folder or a hub id.
    """

    name = 'transformers'

    def _init_loading(self, model_path: str, device: str = 'cpu', dtype: str = 'auto',
                      load_in_4bit: bool = False, allow_download: bool = False,
                      trust_remote_code: bool = False) -> None:
        if dtype not in _DTYPES:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'dtype must be one of {_DTYPES}, got {dtype!r}')
        if not model_path:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'{self.name}: model_path is required (no default model)')
        self.model_path = str(model_path)
        self.device = device
        self.dtype = dtype
        self.load_in_4bit = bool(load_in_4bit)
        self.allow_download = bool(allow_download)
        self.trust_remote_code = bool(trust_remote_code)

    @property
    def local_files_only(self) -> bool:
        """Whether loading may only read local files."""
        return not self.allow_download or hub_offline()

    def _pretrained_kwargs(self) -> dict:
        import torch
        kwargs = {'local_files_only': self.local_files_only,
                  'trust_remote_code': self.trust_remote_code,
                  'dtype': 'auto' if self.dtype == 'auto' else getattr(torch, self.dtype)}
        if self.load_in_4bit:
            if importlib.util.find_spec('bitsandbytes') is None:
                raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                      'load_in_4bit needs the bitsandbytes package')
            from transformers import BitsAndBytesConfig
            compute = torch.float32 if self.dtype in ('auto', 'float32') else \
                getattr(torch, self.dtype)
            kwargs['quantization_config'] = BitsAndBytesConfig(
                load_in_4bit=True, bnb_4bit_quant_type='nf4', bnb_4bit_compute_dtype=compute)
            kwargs['device_map'] = self.device
        return kwargs

    def _from_pretrained(self, auto_class):
        started = time.perf_counter()
        _LOG.info('%s: loading %s weights from %s (device %s, dtype %s, 4-bit %s)', self.name,
                  auto_class.__name__, self.model_path, self.device, self.dtype,
                  self.load_in_4bit)
        try:
            model = auto_class.from_pretrained(self.model_path, **self._pretrained_kwargs())
        except OSError as exc:
            where = ('local files only' if self.local_files_only else 'downloads allowed')
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.name}: cannot load {self.model_path} ({where}): {exc}'
                                  ) from exc
        if not self.load_in_4bit:
            model = model.to(self.device)
        model.eval()
        _LOG.info('%s: %s loaded in %.1f s', self.name, type(model).__name__,
                  time.perf_counter() - started)
        return model


class TransformersBackend(PretrainedLoading, PointingBackend):
    """Base of the transformers backends: the loading parameters and ``from_pretrained``.

    ``model_path`` is a local folder or a hub id; empty means the backend's ``default_model``
    (INVALID_INPUT where the backend has none).
    """

    default_model = ''
    default_prompt = '{noun}'

    def __init__(self, model_path: str = '', device: str = 'cpu', dtype: str = 'auto',
                 load_in_4bit: bool = False, allow_download: bool = False,
                 trust_remote_code: bool = False, prompt_template: str | None = None,
                 **kwargs):
        super().__init__(**kwargs)
        self._init_loading(str(model_path) or self.default_model, device, dtype, load_in_4bit,
                           allow_download, trust_remote_code)
        self.prompt_template = prompt_template or self.default_prompt
        self.model = None
        self.processor = None

    def prompt_for(self, label: str) -> str:
        """The text prompt asking the model for ``label``."""
        return self.prompt_template.format(noun=LABELS[label].prompt_noun)


class Reply(NamedTuple):
    """A VLM's decoded reply to one prompt, and the patch grid (t, h, w) its image was seen at
    where the processor gives one (Qwen-VL's ``image_grid_thw``)."""

    text: str
    grid: tuple[int, int, int] | None


class TransformersVLMBackend(TransformersBackend):
    """Base of the generative VLM backends: prompt, generate in batches, decode."""

    default_prompt = 'Point to all {noun}.'

    def __init__(self, model_path: str = '', max_new_tokens: int = 512,
                 generation_kwargs: dict | None = None, batch_size: int = 8, **kwargs):
        super().__init__(model_path, **kwargs)
        if not isinstance(batch_size, int) or batch_size < 1:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'batch_size must be a positive integer, got {batch_size!r}')
        self.max_new_tokens = int(max_new_tokens)
        self.generation_kwargs = dict(generation_kwargs or {})
        self.batcher = Batcher(self._generate_batch, batch_size)

    def _replies(self, image_rgb: np.ndarray, prompts: list[str]) -> list[Reply]:
        """The model's reply to each prompt about `image_rgb`, in batches shared with the
        other windows in flight."""
        return self.batcher.submit([(image_rgb, prompt) for prompt in prompts])

    def _generate_batch(self, requests: list[tuple[np.ndarray, str]]) -> list[Reply]:
        inputs = self._chat_inputs(requests)
        grids = inputs.get('image_grid_thw')
        return [Reply(text, None if grids is None else tuple(grids[k].tolist()))
                for k, text in enumerate(self._generate(inputs))]

    def _load_processor(self):
        from transformers import AutoProcessor
        kwargs = {'local_files_only': self.local_files_only,
                  'trust_remote_code': self.trust_remote_code}
        try:
            processor = AutoProcessor.from_pretrained(self.model_path, **kwargs)
            problem = f'it gave a {type(processor).__name__}, not a multimodal processor'
        except (ImportError, AttributeError, TypeError, ValueError) as exc:
            processor, problem = None, str(exc)
        if not hasattr(processor, 'image_processor'):
            _LOG.warning('%s: AutoProcessor failed (%s); building an image-only processor',
                         self.name, problem)
            processor = self._image_only_processor(kwargs)
        tokenizer = processor.tokenizer
        tokenizer.padding_side = 'left'
        if tokenizer.pad_token is None:
            tokenizer.pad_token = tokenizer.eos_token
        return processor

    def _image_only_processor(self, kwargs):
        import transformers
        config_file = Path(self.model_path) / 'processor_config.json'
        try:
            class_name = json.loads(config_file.read_text())['processor_class']
            processor_class = getattr(transformers, class_name)
        except (OSError, KeyError, ValueError, AttributeError) as exc:
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.name}: no usable processor_class in {config_file}: {exc}'
                                  ) from exc
        tokenizer = transformers.AutoTokenizer.from_pretrained(self.model_path, **kwargs)
        image_processor = transformers.AutoImageProcessor.from_pretrained(
            self.model_path, backend='pil', **kwargs)
        return processor_without_video(processor_class)(
            image_processor=image_processor, tokenizer=tokenizer,
            chat_template=getattr(tokenizer, 'chat_template', None))

    def _chat_inputs(self, requests: list[tuple[np.ndarray, str]]):
        """The processor's batch of (image, prompt) chats, left-padded, on the model's device."""
        from PIL import Image
        images, texts = [], []
        for image_rgb, prompt in requests:
            image = Image.fromarray(image_rgb)
            messages = [{'role': 'user', 'content': [{'type': 'image', 'image': image},
                                                     {'type': 'text', 'text': prompt}]}]
            images.append(image)
            texts.append(self.processor.apply_chat_template(
                messages, add_generation_prompt=True, tokenize=False))
        return self.processor(images=images, text=texts, padding=True,
                              return_tensors='pt').to(self.model.device)

    def _generate(self, inputs) -> list[str]:
        """Each row's reply: greedy unless `generation_kwargs` say otherwise."""
        import torch
        kwargs = {'max_new_tokens': self.max_new_tokens, 'do_sample': False,
                  **self.generation_kwargs}
        with torch.inference_mode():
            output = self.model.generate(**inputs, **kwargs)
        return self.processor.tokenizer.batch_decode(output[:, inputs['input_ids'].shape[1]:],
                                                     skip_special_tokens=True)
