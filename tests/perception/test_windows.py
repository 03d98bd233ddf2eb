"""Perception over an area in windows (vlpa_perception.area), on synthetic ground with its truth,
against the same backend on the whole image."""
import cv2
import numpy as np
import pytest

from vlpa_perception.area import ArraySource, cut_windows, merge_windows, point_area
from vlpa_perception.labels import AREA_LABELS
from vlpa_perception.pointing import make_backend
from vlpa_perception.pointing.base import PointedObject
from vlpa_perception.synthetic import make_tile


@pytest.fixture(scope='module')
def classical():
    backend = make_backend('classical')
    backend.load()
    return backend


@pytest.mark.parametrize('width, height, window, overlap', [
    (512, 512, 1024, 128), (1536, 700, 512, 96), (2049, 1025, 1024, 192), (1000, 333, 400, 0)])
def test_windows_cover_the_area_and_their_cores_tile_it(width, height, window, overlap):
    windows = cut_windows(width, height, window, overlap)
    owners = np.zeros((height, width), int)
    covered = np.zeros((height, width), int)
    ys, xs = np.mgrid[0:height, 0:width] + 0.5
    for w in windows:
        assert 0 <= w.x and w.x + w.width <= width and 0 <= w.y and w.y + w.height <= height
        assert w.width <= window and w.height <= window
        covered[w.y:w.y + w.height, w.x:w.x + w.width] += 1
        owners += np.vectorize(w.owns)(xs, ys)
        # a window owns only pixels it sees, at least half the overlap from its inner edges
        x0, y0, x1, y1 = w.core
        if x0 > 0:
            assert x0 - w.x >= overlap / 2
        if x1 < width:
            assert w.x + w.width - x1 >= overlap / 2
        if y1 < height:
            assert w.y + w.height - y1 >= overlap / 2
    assert (covered >= 1).all() and (owners == 1).all()
    assert (len(windows) == 1) == (max(width, height) <= window)


def test_windows_that_cannot_advance_are_refused():
    with pytest.raises(ValueError, match='cannot overlap'):
        cut_windows(2000, 2000, 256, 256)
    with pytest.raises(ValueError, match='no windows'):
        cut_windows(0, 100, 256, 32)


def test_a_tile_no_larger_than_a_window_is_pointed_at_as_a_whole(classical):
    image, _truth = make_tile(seed=4, size=512)
    whole = classical.point(image, ['building', 'water'])
    done = []
    windowed = point_area(classical, ArraySource(image), ['building', 'water'], frozenset(),
                          None, [], 1024, 128, progress=lambda *step: done.append(step))
    assert done == [(1, 1)]
    assert [(o.label, o.x, o.y, o.score) for o in windowed] == \
        [(o.label, o.x, o.y, o.score) for o in whole]


def _near(objects, x, y, radius):
    return [o for o in objects if np.hypot(o.x - x, o.y - y) <= radius]


@pytest.mark.parametrize('seed', [11, 12])
def test_buildings_on_seams_are_found_once(classical, seed):
    image, truth = make_tile(seed=seed, size=1024)
    windows = cut_windows(1024, 1024, 256, 96)
    seams = sorted({w.core[0] for w in windows} - {0.0})
    whole = [o for o in classical.point(image, ['building']) if o.label == 'building']
    windowed = point_area(classical, ArraySource(image), ['building'], frozenset(), None, [],
                          256, 96)
    on_seams = 0
    for building in truth.buildings:
        x, y = building.centre
        if not _near(whole, x, y, 8):
            continue
        x0, y0, x1, y1 = building.box
        on_seams += any(x0 <= s <= x1 for s in seams) or any(y0 <= s <= y1 for s in seams)
        assert len(_near(windowed, x, y, 8)) == 1, building
    assert on_seams >= 2, 'the seams should cross some of the buildings found'
    for k, a in enumerate(windowed):
        assert not _near(windowed[k + 1:], a.x, a.y, 6), f'{a} found twice'


def _mask(polygon, size):
    mask = np.zeros((size, size), np.uint8)
    cv2.fillPoly(mask, [np.asarray(polygon, np.int32).reshape(-1, 1, 2)], 1)
    return mask.astype(bool)


def test_a_lake_across_seams_is_one_region(classical):
    image, truth = make_tile(seed=2, size=1024)
    # the lake moved to the middle, where the seams of four windows cross
    centre = truth.lakes[0].mean(axis=0).round().astype(int)
    image = np.roll(image, tuple(512 - centre[::-1]), axis=(0, 1))
    lake = _mask(truth.lakes[0] + (512 - centre), 1024)
    ys, xs = np.nonzero(lake)
    windows = cut_windows(1024, 1024, 600, 32)
    assert len(windows) == 4 and windows[0].core[2:] == (512.0, 512.0)
    assert xs.min() < 512 - 16 and 512 + 16 < xs.max() and ys.min() < 512 - 16 and \
        512 + 16 < ys.max(), 'no window sees the whole lake'
    windowed = point_area(classical, ArraySource(image), ['water'], AREA_LABELS, None, [],
                          600, 32)
    whole = classical.point(image, ['water'])

    def on_lake(objects):
        return [o for o in objects if (_mask(o.region, 1024) & lake).sum() > 0.05 * lake.sum()]
    assert len(on_lake(whole)) == 1
    found = on_lake(windowed)
    assert len(found) == 1, [len(o.region) for o in found]
    region, seen_whole = _mask(found[0].region, 1024), _mask(on_lake(whole)[0].region, 1024)
    assert (region & seen_whole).sum() / (region | seen_whole).sum() > 0.9
    assert lake[int(found[0].y), int(found[0].x)], 'the point lies in the lake'


def test_outlines_merge_only_across_windows_and_only_where_they_overlap():
    square = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], np.int32)
    a = PointedObject('water', 20, 20, 0.4, square)
    b = PointedObject('water', 50, 20, 0.7, square + [30, 0])      # overlaps a
    c = PointedObject('water', 220, 20, 0.9, square + [200, 0])    # apart
    d = PointedObject('building', 30, 30, 0.5, square + [10, 10])  # not an area label
    twin = PointedObject('water', 25, 20, 0.5, square + [5, 0])    # a's own window
    merged = merge_windows([[a, twin], [b, c, d]], frozenset({'water'}))
    water = sorted((o for o in merged if o.label == 'water'), key=lambda o: o.x)
    assert len(water) == 2 and d in merged
    joined = _mask(water[0].region, 300)
    assert joined.sum() == pytest.approx(70 * 40, rel=0.1) and water[0].score == 0.7
    assert water[1] is c
    alone = merge_windows([[a, twin]], frozenset({'water'}))
    assert alone == [a, twin], 'one window: nothing merged'
