"""Molmo pointing through transformers, the paper's model family.

* Molmo2 (native transformers classes): chat template + ``generate``; replies in Molmo2's
  ``coords`` format or Molmo's ``<point(s)>`` tags, both parsed.
* Molmo-7B-O and other Molmo v1 checkpoints: hub remote code (``trust_remote_code=True``, on the
  transformers versions that code supports, 4.46-4.53); its ``processor.process`` and
  ``model.generate_from_batch`` are used when the loaded model has them, one prompt at a time
  (that code's batching is its own); native checkpoints generate in batches.

Replies give percent (v1) or per-mille (v2) coordinates of the original image; no score.
"""

import numpy as np

from .base import PointedObject
from .hf import TransformersVLMBackend
from .parsers import parse_molmo_points


class MolmoBackend(TransformersVLMBackend):
    """Open-vocabulary pointing with a local Molmo or Molmo2 checkpoint."""

    name = 'molmo'
    default_prompt = 'Point to all {noun} in this satellite image.'

    def _load(self) -> None:
        if self.trust_remote_code:
            from transformers import AutoModelForCausalLM
            self.model = self._from_pretrained(AutoModelForCausalLM)
        else:
            from transformers import AutoModelForImageTextToText
            self.model = self._from_pretrained(AutoModelForImageTextToText)
        self.processor = self._load_processor()

    def _reply_v1(self, image_rgb: np.ndarray, prompt: str) -> str:
        from PIL import Image
        from transformers import GenerationConfig
        inputs = self.processor.process(images=[Image.fromarray(image_rgb)], text=prompt)
        inputs = {k: v.to(self.model.device).unsqueeze(0) for k, v in inputs.items()}
        config = GenerationConfig(max_new_tokens=self.max_new_tokens,
                                  stop_strings='<|endoftext|>', **self.generation_kwargs)
        output = self.model.generate_from_batch(inputs, config,
                                                tokenizer=self.processor.tokenizer)
        new_tokens = output[0, inputs['input_ids'].size(1):]
        return self.processor.tokenizer.decode(new_tokens, skip_special_tokens=True)

    def _point(self, image_rgb: np.ndarray, labels: list[str], unused: list[str],
               metres_per_px: float | None) -> list[PointedObject]:
        height, width = image_rgb.shape[:2]
        found = []
        prompts = [self.prompt_for(label) for label in labels]
        if hasattr(self.model, 'generate_from_batch'):  # v1 remote code: one prompt at a time
            texts = [self._reply_v1(image_rgb, prompt) for prompt in prompts]
        else:
            texts = [reply.text for reply in self._replies(image_rgb, prompts)]
        for label, text in zip(labels, texts):
            parsed = parse_molmo_points(text, width, height)
            for reason in parsed.rejected:
                unused.append(f'{label}: ignored part of the reply: {reason}')
            found += [PointedObject(label, p.x, p.y, 1.0) for p in parsed.points]
        return found
