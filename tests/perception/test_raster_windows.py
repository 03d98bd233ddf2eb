"""Large rasters read a window at a time (raster.open_image) and shrunk (read_overview)."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import rasterio
from rasterio.windows import Window as RasterWindow

from raster_helpers import UTM16N, geotiff_transform, write_geotiff
from vlpa_perception import raster
from vlpa_perception.area import ArraySource, cut_windows
from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.raster import open_image, read_image, read_overview

RGB = np.random.default_rng(5).integers(1, 256, size=(700, 900, 3), dtype=np.uint8)


def test_windows_of_a_geotiff_are_its_pixels_and_its_no_data_is_black(tmp_path):
    rgba = np.dstack([RGB, np.full(RGB.shape[:2], 255, np.uint8)])
    rgba[100:300, 200:500, 3] = 0
    write_geotiff(tmp_path / 'area.tif', rgba, photometric='RGB', alpha='YES', tiled=True)
    whole, whole_info = read_image(tmp_path / 'area.tif')
    source, info = open_image(tmp_path / 'area.tif')
    assert (source.width, source.height) == (900, 700) and info.georef == whole_info.georef
    assert info.no_data == () or len(info.no_data) == len(whole_info.no_data) == 1
    for window in cut_windows(900, 700, 256, 32):
        part = source.read(window)
        assert np.array_equal(part, ArraySource(whole).read(window)), window
    assert not source.read(cut_windows(900, 700, 256, 32)[1])[100:200, 200 - 224:].any()


def test_no_data_of_an_area_is_found_from_a_shrunk_mask(tmp_path, monkeypatch):
    grey = RGB[:, :, 0].copy()
    grey[400:650, 100:420] = 0
    write_geotiff(tmp_path / 'grey.tif', grey, nodata=0)
    monkeypatch.setattr(raster, 'MASK_SIDE_PX', 90)   # a tenth of the side
    _source, info = open_image(tmp_path / 'grey.tif')
    (area,) = info.no_data
    xs, ys = area.outline[:, 0], area.outline[:, 1]
    assert xs.min() <= 110 and xs.max() >= 410 and ys.min() <= 410 and ys.max() >= 640
    assert xs.min() >= 80 and xs.max() <= 440 and ys.min() >= 380 and ys.max() <= 670
    assert 100 <= area.inside[0] <= 420 and 400 <= area.inside[1] <= 650
    assert info.notes[-1].startswith('12.7 % of grey.tif has no data')


def test_an_area_past_the_limit_is_refused_before_reading(tmp_path):
    write_geotiff(tmp_path / 'area.tif', RGB)
    with pytest.raises(PerceptionError) as refused:
        open_image(tmp_path / 'area.tif', max_area_px=900 * 700 - 1)
    assert refused.value.code == PerceptionCode.BAD_IMAGE
    assert 'max_area_px' in refused.value.message and '900x700' in refused.value.message


def test_an_overview_is_the_area_shrunk(tmp_path):
    write_geotiff(tmp_path / 'area.tif', RGB)
    overview = read_overview(tmp_path / 'area.tif', 300)
    assert overview.shape == (233, 300, 3)
    assert abs(float(overview.mean()) - float(RGB.mean())) < 2.0
    assert read_overview(tmp_path / 'area.tif', 2000).shape == RGB.shape


SIDE = 12000  # 432 MB of RGB: far more than the child may hold
_CAP_MB = 300


def _write_large(path):
    rows = np.linspace(40, 220, SIDE, dtype=np.uint8)
    with rasterio.open(path, 'w', driver='GTiff', width=SIDE, height=SIDE, count=3,
                       dtype='uint8', crs=UTM16N, tiled=True, compress='deflate',
                       transform=rasterio.Affine.from_gdal(*geotiff_transform(UTM16N))) as out:
        for top in range(0, SIDE, 1000):
            block = np.broadcast_to(rows[None, top:top + 1000, None], (3, 1000, SIDE))
            out.write(np.ascontiguousarray(block), window=RasterWindow(0, top, SIDE, 1000))


def test_a_large_geotiff_is_read_in_the_memory_of_a_window(tmp_path):
    """A child process reads every window of a 12000 px square GeoTIFF and its overview; its
    peak RSS must stay far below the raster's 432 MB (it would not if anything read it whole)."""
    _write_large(tmp_path / 'large.tif')
    child = textwrap.dedent('''
        import sys
        from vlpa_perception.area import cut_windows
        from vlpa_perception.raster import open_image, read_overview
        source, info = open_image(sys.argv[1])
        total = 0
        for window in cut_windows(source.width, source.height, 1024, 192):
            total += int(source.read(window)[::97, ::97, 0].sum())
        overview = read_overview(sys.argv[1], 2048)
        # VmHWM: this program's own peak (ru_maxrss would carry the parent's over exec)
        peak_kb = next(line for line in open('/proc/self/status') if line.startswith('VmHWM'))
        print(total, overview.shape, int(peak_kb.split()[1]) // 1024)
    ''')
    out = subprocess.run([sys.executable, '-c', child, str(tmp_path / 'large.tif')],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    total, *shape, peak_mb = out.stdout.replace('(', ' ').replace(')', ' ').replace(',', ' ') \
        .split()
    assert int(total) > 0 and [int(v) for v in shape] == [2048, 2048, 3]
    assert int(peak_mb) < _CAP_MB, f'peak RSS {peak_mb} MB'
