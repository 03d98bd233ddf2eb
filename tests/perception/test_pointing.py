"""Pointing API: image checks, backend contract, registry, classical backend on synthetic tiles."""
import cv2
import numpy as np
import pytest

from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.pointing import (PointedObject, available_backends, decode_image,
                                      make_backend, validate_image)
from vlpa_perception.synthetic import make_tile


def _code(call, *args, **kwargs):
    with pytest.raises(PerceptionError) as info:
        call(*args, **kwargs)
    return info.value.code


@pytest.fixture(scope='module')
def classical():
    backend = make_backend('classical')
    backend.load()
    return backend


def test_decode_png_and_jpeg_bytes_and_path(tmp_path):
    image, _ = make_tile(seed=1, size=256)
    ok, png = cv2.imencode('.png', cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    assert ok
    decoded = decode_image(png.tobytes())
    assert decoded.dtype == np.uint8 and np.array_equal(decoded, image)
    path = tmp_path / 'tile.png'
    path.write_bytes(png.tobytes())
    assert np.array_equal(decode_image(path), image)
    assert np.array_equal(decode_image(str(path)), image)


@pytest.mark.parametrize('data', [b'', b'not an image at all', b'\x89PNG\r\n\x1a\n' + b'\0' * 40])
def test_decode_corrupt_is_bad_image(data):
    assert _code(decode_image, data) == PerceptionCode.BAD_IMAGE


def test_decode_missing_file_and_wrong_type(tmp_path):
    assert _code(decode_image, tmp_path / 'absent.png') == PerceptionCode.BAD_IMAGE
    assert _code(decode_image, 42) == PerceptionCode.BAD_IMAGE


def test_decode_refuses_huge_png_from_header():
    image = np.zeros((8, 9000, 3), np.uint8)
    ok, png = cv2.imencode('.png', image)
    assert ok
    assert _code(decode_image, png.tobytes()) == PerceptionCode.BAD_IMAGE


def _jpeg_claiming(width: int, height: int) -> bytes:
    """A small real JPEG whose frame header (SOF0) is rewritten to claim width x height."""
    ok, jpeg = cv2.imencode('.jpg', np.zeros((16, 16, 3), np.uint8))
    assert ok
    data = bytearray(jpeg.tobytes())
    sof = data.index(b'\xff\xc0')
    data[sof + 5:sof + 9] = height.to_bytes(2, 'big') + width.to_bytes(2, 'big')
    return bytes(data)


def test_a_jpeg_header_claiming_65000_px_is_refused_before_decoding():
    with pytest.raises(PerceptionError) as info:
        decode_image(_jpeg_claiming(65000, 65000))
    assert info.value.code == PerceptionCode.BAD_IMAGE
    assert 'refused before decoding' in info.value.message
    with pytest.raises(PerceptionError, match='9000x9000 px, larger than 8192'):
        decode_image(_jpeg_claiming(9000, 9000))


@pytest.mark.parametrize('cut', [20, 300, 3000])
def test_a_truncated_or_scrambled_image_is_bad_image_never_another_error(cut):
    image, _ = make_tile(seed=2, size=256)
    for ext in ('.png', '.jpg'):
        ok, encoded = cv2.imencode(ext, image)
        data = encoded.tobytes()
        for broken in (data[:cut], data[:cut] + bytes(np.random.default_rng(cut).integers(
                0, 256, 500, dtype=np.uint8))):
            try:
                decode_image(broken)
            except PerceptionError as exc:
                assert exc.code == PerceptionCode.BAD_IMAGE
            # a truncated JPEG may still decode (grey tail): then it must be a valid image


@pytest.mark.parametrize('image', [
    np.zeros((0, 10, 3), np.uint8), np.zeros((10, 10), np.uint8), np.zeros((10, 10, 4), np.uint8),
    np.zeros((10, 10, 3), np.float32), np.zeros((9000, 2, 3), np.uint8), [[1, 2, 3]]])
def test_bad_arrays_are_bad_image(image):
    assert _code(validate_image, image) == PerceptionCode.BAD_IMAGE


def test_point_before_load_is_not_ready():
    backend = make_backend('classical')
    assert not backend.ready
    image, _ = make_tile(seed=0, size=256)
    assert _code(backend.point, image, ['building']) == PerceptionCode.NOT_READY


def test_labels_are_checked_and_canonicalised(classical):
    image, _ = make_tile(seed=0, size=256)
    assert _code(classical.point, image, ['unicorn']) == PerceptionCode.UNKNOWN_LABEL
    assert _code(classical.point, image, ['roads']) == PerceptionCode.UNKNOWN_LABEL
    assert _code(classical.point, image, []) == PerceptionCode.INVALID_INPUT
    assert _code(classical.point, image, 'building') == PerceptionCode.INVALID_INPUT
    assert _code(classical.point, image, [3]) == PerceptionCode.INVALID_INPUT
    assert classical.check_labels(['Houses', 'lakes', 'building']) == ['building', 'water']


def test_bad_image_through_backend(classical):
    assert _code(classical.point, np.zeros((4, 4), np.uint8), ['building']) == \
        PerceptionCode.BAD_IMAGE


def test_registry():
    assert {'classical', 'molmo', 'qwen_vl', 'remote'} <= set(available_backends())
    assert _code(make_backend, 'yolo') == PerceptionCode.INVALID_INPUT
    assert _code(make_backend, 'classical', no_such_param=1) == PerceptionCode.INVALID_INPUT


def test_backend_failure_is_wrapped():
    class Broken(type(make_backend('classical'))):
        def _point(self, image_rgb, labels, unused, metres_per_px):
            raise RuntimeError('boom')
    backend = Broken()
    backend.load()
    image, _ = make_tile(seed=0, size=256)
    with pytest.raises(PerceptionError) as info:
        backend.point(image, ['building'])
    assert info.value.code == PerceptionCode.BACKEND_FAILURE and 'boom' in info.value.message


def _inside(polygon, x, y, margin=0.0):
    contour = np.asarray(polygon, np.float32).reshape(-1, 1, 2)
    return cv2.pointPolygonTest(contour, (float(x), float(y)), True) >= -margin


def test_classical_building_precision_and_recall_on_synthetic_tiles(classical):
    true_positive = false_positive = truths = 0
    for seed in range(10, 20):
        image, truth = make_tile(seed=seed)
        found = classical.point(image, ['building'])
        assert all(isinstance(o, PointedObject) and o.label == 'building' for o in found)
        assert all(0.0 <= o.score <= 1.0 and o.region.shape[1] == 2 for o in found)
        matched = set()
        for obj in found:
            hits = [i for i, b in enumerate(truth.buildings)
                    if i not in matched and _inside(b.corners, obj.x, obj.y, margin=3.0)]
            if hits:
                matched.add(hits[0])
                true_positive += 1
            else:
                false_positive += 1
        truths += len(truth.buildings)
    precision = true_positive / (true_positive + false_positive)
    recall = true_positive / truths
    assert truths >= 30
    # Measured 0.72 / 0.94 on these seeds when written; the bounds leave a little room.
    assert precision >= 0.65, precision
    assert recall >= 0.85, recall


def test_classical_water_found_inside_every_lake_and_nowhere_else(classical):
    lakes = 0
    for seed in range(10, 20):
        image, truth = make_tile(seed=seed)
        water = classical.point(image, ['lakes'])
        for lake in truth.lakes:
            lakes += 1
            assert any(_inside(lake, o.x, o.y) for o in water), seed
        for obj in water:
            assert any(_inside(lake, obj.x, obj.y) for lake in truth.lakes), seed
            assert len(obj.region) >= 3
    assert lakes >= 5


def test_classical_finds_nothing_on_a_plain_field(classical):
    field = np.full((256, 256, 3), (190, 180, 140), np.uint8)
    assert classical.point(field, ['building', 'water']) == []


def test_synthetic_tiles_are_deterministic():
    first, truth_a = make_tile(seed=7, size=256)
    second, truth_b = make_tile(seed=7, size=256)
    other, _ = make_tile(seed=8, size=256)
    assert first.shape == (256, 256, 3) and first.dtype == np.uint8
    assert np.array_equal(first, second)
    assert [b.centre for b in truth_a.buildings] == [b.centre for b in truth_b.buildings]
    assert not np.array_equal(first, other)
    with pytest.raises(ValueError):
        make_tile(seed=0, size=128)


def _grass(size=256, seed=3):
    rng = np.random.default_rng(seed)
    grass = np.full((size, size, 3), (95, 130, 60), np.float32) + rng.normal(0, 4, (size, size, 3))
    return grass


def test_classical_finds_large_roofs_at_their_centre(classical):
    tile = _grass()
    cv2.rectangle(tile, (40, 50), (139, 119), (225, 225, 222), -1)      # 100 x 70 px warehouse
    cv2.rectangle(tile, (170, 150), (229, 179), (215, 215, 215), -1)    # L-shaped roof:
    cv2.rectangle(tile, (170, 180), (189, 229), (215, 215, 215), -1)    # two wings
    found = classical.point(np.clip(tile, 0, 255).astype(np.uint8), ['building'])
    assert len(found) == 2, [(o.x, o.y) for o in found]
    warehouse = min(found, key=lambda o: abs(o.x - 90) + abs(o.y - 85))
    assert (warehouse.x, warehouse.y) == pytest.approx((89.5, 84.5), abs=1.5)
    corner = [o for o in found if o is not warehouse][0]
    inside_l = (170 <= corner.x <= 229 and 150 <= corner.y <= 179) or \
        (170 <= corner.x <= 189 and 150 <= corner.y <= 229)
    assert inside_l, (corner.x, corner.y)


def test_classical_small_roofs_need_vegetation_around_them(classical):
    on_grass = _grass()
    cv2.rectangle(on_grass, (120, 120), (135, 131), (200, 200, 204), -1)
    soil = np.full((256, 256, 3), (150, 140, 125), np.float32)
    soil += np.random.default_rng(4).normal(0, 4, soil.shape)
    cv2.rectangle(soil, (120, 120), (135, 131), (235, 235, 238), -1)
    found = classical.point(np.clip(on_grass, 0, 255).astype(np.uint8), ['building'])
    assert [(round(o.x), round(o.y)) for o in found] == [(128, 126)]
    bare = classical.point(np.clip(soil, 0, 255).astype(np.uint8), ['building'])
    assert bare == []
    permissive = make_backend('classical', min_vegetation_ring=0.0)
    permissive.load()
    assert len(permissive.point(np.clip(soil, 0, 255).astype(np.uint8), ['building'])) == 1
