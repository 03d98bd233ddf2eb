"""The classical backend in metres (any ground resolution) and with work linear in pixels."""
import cv2
import numpy as np
import pytest

from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.pointing import classical, make_backend
from vlpa_perception.synthetic import make_tile


@pytest.fixture(scope='module')
def backend():
    backend = make_backend('classical')
    backend.load()
    return backend


def _matched(a, b, tolerance_px):
    """How many objects of `a` have an object of `b` of the same label within tolerance."""
    return sum(any(o.label == p.label and np.hypot(o.x - p.x, o.y - p.y) <= tolerance_px
                   for p in b) for o in a)


@pytest.mark.parametrize('factor', [2.0, 0.5])
def test_a_resampled_copy_gives_the_same_detections(backend, factor):
    """A 1.5 m/px tile and its copy at 0.75 m/px (2x the pixels) or 3 m/px (half), each with
    its own ground resolution: the same objects at the same ground positions (over six tiles,
    90 % of the objects of either within 3 px of one of the other's; measured 92 % and 96 %
    at 2x, 100 % at 0.5x)."""
    counts, matched = np.zeros(2), np.zeros(2)
    for seed in range(10, 16):
        tile, _ = make_tile(seed=seed)
        size = int(512 * factor)
        copy = cv2.resize(tile, (size, size), interpolation=cv2.INTER_LINEAR if factor > 1
                          else cv2.INTER_AREA)
        if factor < 1:
            # Houses of a few pixels are beyond the working grid's reach when the tile is
            # coarser than it: compare the coarse copy with its own upsampled self.
            tile = cv2.resize(copy, (512, 512), interpolation=cv2.INTER_LINEAR)
        original = backend.point(tile, ['building', 'water'], metres_per_px=1.5)
        resampled = backend.point(copy, ['building', 'water'], metres_per_px=1.5 / factor)
        assert all(0 <= o.x < size and 0 <= o.y < size for o in resampled)
        back = [type(o)(o.label, (o.x + 0.5) / factor - 0.5, (o.y + 0.5) / factor - 0.5,
                        o.score) for o in resampled]
        counts += len(original), len(back)
        matched += _matched(original, back, 3.0), _matched(back, original, 3.0)
    assert counts[0] >= 40
    assert (matched / counts >= 0.9).all(), (matched, counts)


def test_pixel_scale_without_resolution_differs(backend):
    """Without its ground resolution a 2x copy is read at 1.5 m/px and its houses look 4x
    larger: the resolution is what makes the detections agree."""
    tile, _ = make_tile(seed=10)
    copy = cv2.resize(tile, (1024, 1024), interpolation=cv2.INTER_LINEAR)
    scaled = backend.point(copy, ['building'], metres_per_px=0.75)
    unscaled = backend.point(copy, ['building'])
    assert _matched(scaled, unscaled, 6.0) < 0.5 * len(scaled), (len(scaled), len(unscaled))


@pytest.mark.parametrize('value', [0.0, -1.0, float('nan'), float('inf')])
def test_a_bad_ground_resolution_is_invalid_input(backend, value):
    tile, _ = make_tile(seed=1, size=256)
    with pytest.raises(PerceptionError) as info:
        backend.point(tile, ['building'], metres_per_px=value)
    assert info.value.code == PerceptionCode.INVALID_INPUT


class _CountingCv2:
    """cv2 whose calls add the sizes of their array arguments to `pixels` (the work done)."""

    def __init__(self):
        self.pixels = 0

    def __getattr__(self, name):
        target = getattr(cv2, name)
        if not callable(target) or isinstance(target, type):
            return target

        def counted(*args, **kwargs):
            self.pixels += sum(a.shape[0] * (a.shape[1] if a.ndim > 1 else 1)
                               for a in (*args, *kwargs.values()) if isinstance(a, np.ndarray))
            return target(*args, **kwargs)
        return counted


def _lakes_and_roofs(repeat: int) -> np.ndarray:
    """`repeat` x `repeat` copies of a 256 px cell with four ponds and four large roofs."""
    cell = np.full((256, 256, 3), (95, 130, 60), np.float32)
    cell += np.random.default_rng(5).normal(0, 4, cell.shape)
    for i, (x, y) in enumerate([(50, 50), (180, 60), (60, 190), (190, 190)]):
        cv2.ellipse(cell, (x, y), (28, 18), 0.0, 0, 360, (45, 62, 70), -1)
        cv2.rectangle(cell, (x - 20 + 100 * (i % 2 == 0), y + 30),
                      (x + 10 + 100 * (i % 2 == 0), y + 52), (225, 225, 222), -1)
    cell = np.clip(cell, 0, 255).astype(np.uint8)
    return np.tile(cell, (repeat, repeat, 1))


def test_work_grows_linearly_with_pixels(backend, monkeypatch):
    """Four times the pixels with four times the ponds and roofs: about four times the OpenCV
    work (whole-image work per component would make it sixteen)."""
    work, found = [], []
    for repeat in (2, 4):
        counter = _CountingCv2()
        monkeypatch.setattr(classical, 'cv2', counter)
        found.append(backend.point(_lakes_and_roofs(repeat), ['building', 'water']))
        monkeypatch.undo()
        work.append(counter.pixels)
    assert sum(o.label == 'water' for o in found[0]) >= 12
    assert sum(o.label == 'water' for o in found[1]) == 4 * sum(o.label == 'water'
                                                                for o in found[0])
    assert work[1] / work[0] == pytest.approx(4.0, rel=0.1), work
