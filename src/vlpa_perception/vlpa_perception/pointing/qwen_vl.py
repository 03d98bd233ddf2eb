"""Qwen2.5-VL / Qwen3-VL grounding through transformers (native classes, no remote code).

The model is asked for JSON points (``point_2d``) or boxes (``bbox_2d``, kept as regions).
Qwen3-VL answers in 0..1000 of the image; Qwen2.5-VL in pixels of its resized input image,
whose size comes from the processor's ``image_grid_thw`` (patches) times the patch size.
"""

import numpy as np

from ..errors import PerceptionCode, PerceptionError
from .base import PointedObject
from .hf import TransformersVLMBackend
from .parsers import parse_qwen_points

_PROMPTS = {
    'point': ('Locate every one of the {noun} in the image and output their point coordinates '
              'in JSON format as [{{"point_2d": [x, y], "label": "{noun}"}}].'),
    'bbox': ('Locate every one of the {noun} in the image and output their bounding boxes in '
             'JSON format as [{{"bbox_2d": [x1, y1, x2, y2], "label": "{noun}"}}].'),
}


class QwenVLBackend(TransformersVLMBackend):
    """Open-vocabulary pointing with a local Qwen2.5-VL or Qwen3-VL checkpoint."""

    name = 'qwen_vl'
    default_model = 'Qwen/Qwen2.5-VL-7B-Instruct'

    def __init__(self, model_path: str = '', output: str = 'point', **kwargs):
        if output not in _PROMPTS:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f"output must be 'point' or 'bbox', got {output!r}")
        kwargs.setdefault('prompt_template', _PROMPTS[output])
        super().__init__(model_path, **kwargs)
        self.relative_coords = False

    def _load(self) -> None:
        from transformers import AutoModelForImageTextToText
        self.model = self._from_pretrained(AutoModelForImageTextToText)
        model_type = self.model.config.model_type
        if not model_type.startswith(('qwen2_5_vl', 'qwen2_vl', 'qwen3_vl')):
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.model_path} is a {model_type!r} model, not Qwen-VL')
        self.relative_coords = model_type.startswith('qwen3_vl')
        self.processor = self._load_processor()

    def _point(self, image_rgb: np.ndarray, labels: list[str], unused: list[str],
               metres_per_px: float | None) -> list[PointedObject]:
        height, width = image_rgb.shape[:2]
        found = []
        replies = self._replies(image_rgb, [self.prompt_for(label) for label in labels])
        for label, reply in zip(labels, replies):
            if self.relative_coords:
                space = (1000.0, 1000.0)
            else:
                _, grid_h, grid_w = reply.grid
                patch = self.processor.image_processor.patch_size
                space = (float(grid_w * patch), float(grid_h * patch))
            parsed = parse_qwen_points(reply.text, width, height, space)
            for reason in parsed.rejected:
                unused.append(f'{label}: ignored part of the reply: {reason}')
            for point in parsed.points:
                region = None
                if point.box is not None:
                    x0, y0, x1, y1 = point.box
                    region = np.round([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]).astype(np.int32)
                found.append(PointedObject(label, point.x, point.y, 1.0, region))
        return found
