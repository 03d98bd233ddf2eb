"""The one response format of every pointing backend, and the backend base class."""
from dataclasses import dataclass
import logging

import numpy as np

from ..errors import PerceptionCode, PerceptionError
from ..labels import canonical_label
from ..loading import LoadOnce
from .image import MAX_SIDE_PX, validate_image

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class PointedObject:
    """One object found in an image: pixel point (x right, y down), canonical label, score.

    ``score`` is in [0, 1] (1.0 where a backend gives no confidence, e.g. a VLM's points).
    ``region`` is the object's outline as an Nx2 int32 array of pixel vertices, or None.
    """

    label: str
    x: float
    y: float
    score: float
    region: np.ndarray | None = None


class PointingBackend(LoadOnce):
    """Finds objects of given labels in an RGB image.

    Subclasses implement :meth:`_load` (weights, once) and :meth:`_point`; the base class checks
    readiness, the image and the labels, and turns unexpected failures into BACKEND_FAILURE.
    ``supported_labels`` is None for open-vocabulary backends, else the set they can find.
    """

    name = 'base'
    supported_labels: frozenset[str] | None = None
    # An area is pointed at in windows of this side, overlapping by this (vlpa_perception.area),
    # in the backend's working pixels: what one call sees well.
    window_px = 1024
    overlap_px = 128

    def __init__(self, max_side_px: int = MAX_SIDE_PX):
        super().__init__()
        self.max_side_px = int(max_side_px)

    def point(self, image_rgb: np.ndarray, labels: list[str],
              notes: list[str] | None = None,
              metres_per_px: float | None = None) -> list[PointedObject]:
        """Points at every object of each label in ``image_rgb`` (HxWx3 uint8 RGB).

        Labels may be any synonym ("lakes"); results carry canonical labels. An empty result is
        a valid answer (nothing found). What a backend could not use (e.g. a part of a model's
        reply that is not a point on the image) is logged and, when ``notes`` is given,
        appended to it, one line each, so that nothing is left out unsaid. ``metres_per_px`` is
        the ground size of a pixel when known (from the geo-reference); backends whose
        parameters are in metres use it, the others ignore it. Raises PerceptionError:
        NOT_READY before load(), BAD_IMAGE, UNKNOWN_LABEL, INVALID_INPUT (no labels, a ground
        resolution that is not a positive number), BACKEND_FAILURE, TIMEOUT.
        """
        if not self._ready:
            raise PerceptionError(PerceptionCode.NOT_READY,
                                  f'{self.name}: backend not loaded yet (call load())')
        validate_image(image_rgb, self.max_side_px)
        canonical = self.check_labels(labels)
        if metres_per_px is not None and not (np.isfinite(metres_per_px) and metres_per_px > 0):
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  f'metres_per_px must be a positive number, got {metres_per_px}')
        unused = []
        try:
            found = self._point(image_rgb, canonical, unused, metres_per_px)
        except PerceptionError:
            raise
        except Exception as exc:
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.name}: {type(exc).__name__}: {exc}') from exc
        for note in unused:
            _LOG.warning('%s: %s', self.name, note)
        if notes is not None:
            notes.extend(f'{self.name}: {note}' for note in unused)
        _LOG.debug('%s: %d objects for %s', self.name, len(found), canonical)
        return found

    def windowing(self, metres_per_px: float | None) -> tuple[int, int]:
        """(window side, overlap) in the pixels of an image of `metres_per_px`."""
        return self.window_px, self.overlap_px

    def check_labels(self, labels: list[str]) -> list[str]:
        """Canonical labels (order kept, duplicates removed); UNKNOWN_LABEL if unsupported."""
        if isinstance(labels, str) or not labels:
            raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                  'labels must be a non-empty list of strings')
        canonical = []
        for label in labels:
            if not isinstance(label, str):
                raise PerceptionError(PerceptionCode.INVALID_INPUT,
                                      f'labels must be strings, got {label!r}')
            name = canonical_label(label)
            if self.supported_labels is not None and name not in self.supported_labels:
                raise PerceptionError(
                    PerceptionCode.UNKNOWN_LABEL,
                    f'{self.name} cannot find {name!r}; it supports '
                    f'{", ".join(sorted(self.supported_labels))}')
            if name not in canonical:
                canonical.append(name)
        return canonical

    def _point(self, image_rgb: np.ndarray, labels: list[str], unused: list[str],
               metres_per_px: float | None) -> list[PointedObject]:
        """The objects of canonical ``labels``; appends what could not be used to ``unused``."""
        raise NotImplementedError
