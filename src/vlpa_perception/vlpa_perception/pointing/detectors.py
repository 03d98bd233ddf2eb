"""Open-vocabulary detectors through transformers: Grounding DINO and OWLv2 (native classes).

Both take text queries and return scored boxes; a box becomes a :class:`PointedObject` whose
point is the box centre and whose region is the box as a 4-vertex polygon (top-left, top-right,
bottom-right, bottom-left). Boxes scoring at or below ``threshold`` are dropped, overlapping
boxes of one label are merged by non-maximum suppression (IoU above ``nms_iou``), and at most
``max_objects`` per label are kept, best first.

* ``grounding_dino``: one forward pass per label with the phrase ``'{noun}.'``; its box score is
  the best token probability of the phrase (``text_threshold`` only picks which words of the
  phrase the box matched, which the label already says).
* ``owlv2``: one forward pass for all labels, one text query each; OWLv2 pads the image to a
  square (bottom and right), so boxes reaching into the padding are clipped to the image and
  boxes wholly inside it dropped.

Image processors: without torchvision (see ENVIRONMENT.md) ``AutoProcessor`` picks the PIL
image processors of both models, which need nothing beyond Pillow.
"""
import logging

import cv2
import numpy as np

from ..errors import PerceptionCode, PerceptionError
from .base import PointedObject
from .hf import TransformersBackend

_LOG = logging.getLogger(__name__)


def boxes_to_objects(label: str, boxes, scores, width: int, height: int,
                     threshold: float = 0.0, nms_iou: float = 0.5,
                     max_objects: int = 100) -> list[PointedObject]:
    """PointedObjects of ``label`` from Nx4 (x0, y0, x1, y1) pixel boxes and N scores.

    Boxes are clipped to the ``width`` x ``height`` image; boxes with no area inside it or a
    score not above ``threshold`` are dropped; the rest go through non-maximum suppression and
    are returned best first, at most ``max_objects``.
    """
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    scores = np.asarray(scores, np.float64).reshape(-1)
    if len(boxes) != len(scores):
        raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                              f'{len(boxes)} boxes but {len(scores)} scores')
    x0, x1 = (np.clip(boxes[:, i], 0.0, width) for i in (0, 2))
    y0, y1 = (np.clip(boxes[:, i], 0.0, height) for i in (1, 3))
    keep = (scores > threshold) & (x1 > x0) & (y1 > y0) & np.isfinite(scores)
    outside = int(((scores > threshold) & ~keep).sum())
    if outside:
        _LOG.debug('%s: %d boxes above the threshold lie outside the image', label, outside)
    index = np.flatnonzero(keep)
    rects = np.column_stack([x0, y0, x1 - x0, y1 - y0])[index]
    chosen = cv2.dnn.NMSBoxes(rects.tolist(), scores[index].tolist(), float(threshold),
                              float(nms_iou)) if len(index) else []
    chosen = sorted(index[np.asarray(chosen, int).reshape(-1)], key=lambda i: -scores[i])
    objects = []
    for i in chosen[:max_objects]:
        corners = np.array([[x0[i], y0[i]], [x1[i], y0[i]], [x1[i], y1[i]], [x0[i], y1[i]]])
        region = np.clip(np.round(corners), 0, [width - 1, height - 1]).astype(np.int32)
        objects.append(PointedObject(label, float((x0[i] + x1[i]) / 2),
                                     float((y0[i] + y1[i]) / 2), float(scores[i]), region))
    return objects


class DetectorBackend(TransformersBackend):
    """Base of the detector backends: load, run the model, turn boxes into objects.

    ``threshold`` (score, in [0, 1)), ``nms_iou`` (in (0, 1]) and ``max_objects`` (per label)
    apply to every label; the loading parameters are those of :class:`TransformersBackend`.
    """

    model_types: tuple[str, ...] = ()

    def __init__(self, model_path: str = '', threshold: float = 0.3, nms_iou: float = 0.5,
                 max_objects: int = 100, **kwargs):
        super().__init__(model_path, **kwargs)
        if not 0.0 <= threshold < 1.0:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'threshold must be in [0, 1), got {threshold}')
        if not 0.0 < nms_iou <= 1.0:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'nms_iou must be in (0, 1], got {nms_iou}')
        if max_objects < 1:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'max_objects must be >= 1, got {max_objects}')
        self.threshold = float(threshold)
        self.nms_iou = float(nms_iou)
        self.max_objects = int(max_objects)

    def _load(self) -> None:
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor
        self.model = self._from_pretrained(AutoModelForZeroShotObjectDetection)
        model_type = self.model.config.model_type
        if model_type not in self.model_types:
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.model_path} is a {model_type!r} model, not '
                                  f'{" or ".join(self.model_types)}')
        self.processor = AutoProcessor.from_pretrained(
            self.model_path, local_files_only=self.local_files_only,
            trust_remote_code=self.trust_remote_code)
        _LOG.info('%s: processor %s with %s', self.name, type(self.processor).__name__,
                  type(self.processor.image_processor).__name__)

    def _inputs(self, image_rgb: np.ndarray, text):
        from PIL import Image
        inputs = self.processor(images=[Image.fromarray(image_rgb)], text=text,
                                return_tensors='pt').to(self.model.device)
        inputs['pixel_values'] = inputs['pixel_values'].to(self.model.dtype)
        return inputs

    def _forward(self, inputs):
        import torch
        with torch.inference_mode():
            return self.model(**inputs)

    def _point(self, image_rgb: np.ndarray, labels: list[str], unused: list[str],
               metres_per_px: float | None) -> list[PointedObject]:
        height, width = image_rgb.shape[:2]
        found = []
        for label, result in self._detect(image_rgb, labels):
            found += boxes_to_objects(label, result['boxes'].float().cpu().numpy(),
                                      result['scores'].float().cpu().numpy(), width, height,
                                      self.threshold, self.nms_iou, self.max_objects)
        return found

    def _detect(self, image_rgb: np.ndarray, labels: list[str]):
        """(label, post-processed result with 'boxes' and 'scores' tensors) pairs."""
        raise NotImplementedError


class GroundingDinoBackend(DetectorBackend):
    """Grounding DINO (IDEA-Research) zero-shot detection, one phrase per label."""

    name = 'grounding_dino'
    default_model = 'IDEA-Research/grounding-dino-tiny'
    default_prompt = '{noun}.'
    model_types = ('grounding-dino',)

    def __init__(self, model_path: str = '', threshold: float = 0.35,
                 text_threshold: float = 0.25, **kwargs):
        super().__init__(model_path, threshold=threshold, **kwargs)
        self.text_threshold = float(text_threshold)

    def _detect(self, image_rgb: np.ndarray, labels: list[str]):
        height, width = image_rgb.shape[:2]
        for label in labels:
            inputs = self._inputs(image_rgb, [self.prompt_for(label).lower()])
            outputs = self._forward(inputs)
            result = self.processor.post_process_grounded_object_detection(
                outputs, inputs['input_ids'], threshold=self.threshold,
                text_threshold=self.text_threshold, target_sizes=[(height, width)])[0]
            yield label, result


class Owlv2Backend(DetectorBackend):
    """OWLv2 (Google) zero-shot detection, one text query per label, all in one pass."""

    name = 'owlv2'
    default_model = 'google/owlv2-base-patch16-ensemble'
    default_prompt = 'a satellite photo of {noun}'
    model_types = ('owlv2',)

    def __init__(self, model_path: str = '', threshold: float = 0.1, **kwargs):
        super().__init__(model_path, threshold=threshold, **kwargs)

    def _detect(self, image_rgb: np.ndarray, labels: list[str]):
        height, width = image_rgb.shape[:2]
        inputs = self._inputs(image_rgb, [[self.prompt_for(label) for label in labels]])
        outputs = self._forward(inputs)
        result = self.processor.post_process_grounded_object_detection(
            outputs, threshold=self.threshold, target_sizes=[(height, width)])[0]
        for index, label in enumerate(labels):
            mine = result['labels'] == index
            yield label, {'boxes': result['boxes'][mine], 'scores': result['scores'][mine]}
