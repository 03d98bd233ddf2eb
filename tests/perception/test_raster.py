"""Image files' own geo-reference (GeoTIFF tags, world files) and `vlpa plan`'s goal from it."""
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import rasterio
from pyproj import CRS

from raster_helpers import (DEGREES_PER_PX, NW, UTM16N, WGS84, geotiff_transform, pyproj_latlon,
                            write_geotiff)
from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.raster import no_data_areas, read_image, read_info, resolve_georef
from vlpa_planning.geo import GeoReference

RGB = np.random.default_rng(3).integers(1, 256, size=(40, 60, 3), dtype=np.uint8)


def _refused(code, call, *args, **kwargs) -> str:
    with pytest.raises(PerceptionError) as caught:
        call(*args, **kwargs)
    assert caught.value.code == code, caught.value.message
    return caught.value.message


@pytest.mark.parametrize('crs', [UTM16N, WGS84])
def test_a_geotiff_gives_its_transform_crs_and_bands(tmp_path, crs):
    path = tmp_path / 'area.tif'
    transform = write_geotiff(path, RGB, crs)
    info = read_info(path)
    assert (info.width_px, info.height_px, info.source) == (60, 40, 'GeoTIFF tags')
    assert info.georef.crs == crs and info.georef.transform == pytest.approx(transform)
    lat, lon = pyproj_latlon(crs, transform, [0.5, 59.5], [0.5, 39.5])
    assert info.georef.pixel_to_latlon(59.5, 39.5) == pytest.approx((lat[1], lon[1]), abs=1e-11)
    image, again = read_image(path)
    assert again == info and np.array_equal(image, RGB)


def test_bands_nodata_and_sample_types(tmp_path):
    grey = RGB[:, :, 0].copy()
    grey[:10] = 0
    write_geotiff(tmp_path / 'grey.tif', grey, nodata=0)
    image, info = read_image(tmp_path / 'grey.tif')
    assert np.array_equal(image, np.repeat(grey[:, :, None], 3, axis=2))
    assert info.notes == ('25 % of grey.tif has no data (nodata or transparent): kept out of '
                          'the route as "no imagery" areas, read as black by the backend',)
    (band,) = info.no_data   # rows 0-9, all 60 columns
    xs, ys = band.outline[:, 0], band.outline[:, 1]
    assert (xs.min(), xs.max(), ys.min()) == (0.0, 59.0, 0.0) and 8.5 <= ys.max() <= 10.0
    assert 0.0 <= band.inside[1] <= 9.0 and 0.0 <= band.inside[0] <= 59.0
    rgba = np.dstack([RGB, np.full(RGB.shape[:2], 255, np.uint8)])
    rgba[:4, :, 3] = 0
    write_geotiff(tmp_path / 'rgba.tif', rgba, photometric='RGB', alpha='YES')
    image, info = read_image(tmp_path / 'rgba.tif')
    assert np.array_equal(image[4:], RGB[4:]) and not image[:4].any()
    assert info.notes[0].startswith('10 % of rgba.tif has no data')
    assert len(info.no_data) == 1
    write_geotiff(tmp_path / 'deep.tif', RGB.astype(np.uint16) * 200)
    assert 'uint16 samples' in _refused(PerceptionCode.BAD_IMAGE, read_image,
                                        tmp_path / 'deep.tif')


def test_no_data_areas_are_each_outlined_and_specks_left_out():
    valid = np.ones((80, 100), bool)
    valid[20:40, 10:30] = False          # a square hole
    valid[:, 90:] = False                # a strip on the right edge
    valid[70, 50] = False                # one noisy pixel
    areas = sorted(no_data_areas(valid), key=lambda a: a.inside[0])
    assert len(areas) == 2
    hole, strip = areas
    assert cv2.contourArea(hole.outline.astype(np.float32)) == pytest.approx(19 * 19, rel=0.1)
    assert hole.inside == pytest.approx((19.5, 29.5), abs=1.0)
    assert strip.outline[:, 0].max() == 99.0 and strip.outline[:, 1].max() == 79.0
    for area in areas:   # the point inside is inside
        x, y = area.inside
        assert not valid[int(round(y)), int(round(x))]


def test_bad_tiffs_are_bad_image(tmp_path):
    write_geotiff(tmp_path / 'big.tif', RGB)
    says = _refused(PerceptionCode.BAD_IMAGE, read_image, tmp_path / 'big.tif', max_side_px=50)
    assert '60x40 px, larger than 50 px a side (refused before reading)' in says
    (tmp_path / 'torn.tif').write_bytes(b'II*\x00' + bytes(100))
    assert 'not a readable TIFF' in _refused(PerceptionCode.BAD_IMAGE, read_info,
                                             tmp_path / 'torn.tif')
    assert 'cannot read' in _refused(PerceptionCode.BAD_IMAGE, read_info, tmp_path / 'no.tif')
    with rasterio.open(tmp_path / 'gcps.tif', 'w', driver='GTiff', width=60, height=40, count=3,
                       dtype='uint8', gcps=[rasterio.control.GroundControlPoint(0, 0, NW[1],
                                                                                NW[0])],
                       crs=WGS84) as out:
        out.write(np.moveaxis(RGB, -1, 0))
    assert 'ground control points' in _refused(PerceptionCode.BAD_IMAGE, read_info,
                                               tmp_path / 'gcps.tif')


def _world_file(path, a, d, b, e, c, f):
    path.write_text('\n'.join(str(v) for v in (a, d, b, e, c, f)) + '\n')


def test_a_world_file_beside_a_png_matches_gdal(tmp_path):
    """The world file names pixel centres; the transform, as GDAL's own reader (rasterio
    opening the PNG) gives it, names the outer corner."""
    png = tmp_path / 'tile.png'
    cv2.imwrite(str(png), RGB)
    east, north = geotiff_transform(UTM16N)[0], geotiff_transform(UTM16N)[3]
    _world_file(tmp_path / 'tile.pgw', 1.5, 0.0, 0.0, -1.5, east + 0.75, north - 0.75)
    (tmp_path / 'tile.prj').write_text(CRS.from_user_input(UTM16N).to_wkt('WKT1_ESRI'))
    info = read_info(png)
    with rasterio.open(png) as gdal:
        assert info.georef.transform == pytest.approx(gdal.transform.to_gdal(), abs=1e-9)
    assert info.georef.crs == UTM16N
    assert info.source == 'world file tile.pgw, CRS from tile.prj' and not info.notes
    assert info.georef.pixel_to_latlon(0, 0) == pytest.approx(NW, abs=1e-9)
    image, again = read_image(png)
    assert again == info and np.array_equal(image, RGB[:, :, ::-1])


def test_world_files_without_a_crs_and_broken_ones(tmp_path):
    jpg = tmp_path / 'tile.jpg'
    cv2.imwrite(str(jpg), RGB)
    lon_px, lat_px = DEGREES_PER_PX
    _world_file(tmp_path / 'tile.jgw', lon_px, 0.0, 0.0, -lat_px, NW[1] + lon_px / 2,
                NW[0] - lat_px / 2)
    info = read_info(jpg)
    assert info.georef.crs == WGS84 and info.georef.pixel_to_latlon(0, 0) == pytest.approx(NW)
    assert 'names no CRS' in info.notes[0] and 'EPSG:4326' in info.notes[0]
    east, north = geotiff_transform(UTM16N)[0], geotiff_transform(UTM16N)[3]
    _world_file(tmp_path / 'tile.jgw', 1.5, 0.0, 0.0, -1.5, east, north)
    assert 'out of range' in _refused(PerceptionCode.BAD_IMAGE, read_info, jpg)
    (tmp_path / 'tile.jgw').write_text('1.5\n0\n0\n')
    assert 'holds 6 numbers, it has 3' in _refused(PerceptionCode.BAD_IMAGE, read_info, jpg)
    (tmp_path / 'tile.jgw').unlink()
    plain = read_info(jpg)
    assert (plain.width_px, plain.height_px, plain.georef) == (60, 40, None)


@pytest.mark.filterwarnings('ignore::rasterio.errors.NotGeoreferencedWarning')
def test_a_tiff_without_tags_takes_its_tfw(tmp_path):
    with rasterio.open(tmp_path / 'scan.tif', 'w', driver='GTiff', width=60, height=40, count=3,
                       dtype='uint8') as out:
        out.write(np.moveaxis(RGB, -1, 0))
    assert read_info(tmp_path / 'scan.tif').georef is None
    lon_px, lat_px = DEGREES_PER_PX
    _world_file(tmp_path / 'scan.tfw', lon_px, 0.0, 0.0, -lat_px, NW[1] + lon_px / 2,
                NW[0] - lat_px / 2)
    info = read_info(tmp_path / 'scan.tif')
    assert info.source == 'world file scan.tfw'
    assert info.georef.transform == pytest.approx(geotiff_transform(WGS84))


def test_a_given_reference_must_agree_with_the_files(tmp_path):
    write_geotiff(tmp_path / 'deg.tif', RGB, WGS84)
    info = read_info(tmp_path / 'deg.tif')
    same = GeoReference(NW[0], NW[1], NW[0] - 40 * DEGREES_PER_PX[1],
                        NW[1] + 60 * DEGREES_PER_PX[0], 60, 40)
    assert resolve_georef(same, info) is info.georef
    shifted = GeoReference(same.nw_lat + DEGREES_PER_PX[1], same.nw_lon, same.se_lat,
                           same.se_lon, 60, 40)
    says = _refused(PerceptionCode.INVALID_INPUT, resolve_georef, shifted, info, '--bounds')
    assert says.startswith('--bounds contradicts the geo-reference of ') and 'EPSG:4326' in says
    assert 'a corner lies 1.0 px from where the file puts it' in says
    write_geotiff(tmp_path / 'utm.tif', RGB, UTM16N)
    utm = read_info(tmp_path / 'utm.tif')
    box = GeoReference(*utm.georef.bounds_latlon(), 60, 40)
    assert 'contradicts' in _refused(PerceptionCode.INVALID_INPUT, resolve_georef, box, utm)
    png = tmp_path / 'plain.png'
    cv2.imwrite(str(png), RGB)
    assert resolve_georef(same, read_info(png)) is same
    assert resolve_georef(None, read_info(png)) is None


def _plan_args(image, bounds=None):
    return SimpleNamespace(image=str(image), bounds=bounds, instruction='fly over the houses',
                           out='out', connection=None, upload=False, home=None,
                           home_source='')


@pytest.fixture
def no_pixels(monkeypatch):
    """Any pixel decoding fails the test: `vlpa plan` reads headers only."""
    def decoded(*_args, **_kwargs):
        raise AssertionError('pixels decoded')
    monkeypatch.setattr('vlpa_perception.raster.decode_image', decoded)
    monkeypatch.setattr(rasterio.io.DatasetReader, 'read', decoded)
    monkeypatch.setattr(cv2, 'imread', decoded)
    monkeypatch.setattr(cv2, 'imdecode', decoded)


def test_vlpa_plan_takes_the_files_georeference_and_refuses_contradictions(tmp_path,
                                                                           no_pixels, capsys):
    pytest.importorskip('rclpy')
    from vlpa_bringup.plan_client import build_goal
    write_geotiff(tmp_path / 'utm.tif', RGB, UTM16N)
    goal = build_goal(_plan_args(tmp_path / 'utm.tif'))
    assert goal.image_path == str(tmp_path / 'utm.tif') and goal.georef.width_px == 0
    box = ','.join(str(v) for v in read_info(tmp_path / 'utm.tif').georef.bounds_latlon())
    with pytest.raises(SystemExit, match=r'vlpa plan: INVALID_INPUT \(4\): --bounds contradicts'):
        build_goal(_plan_args(tmp_path / 'utm.tif', box))
    write_geotiff(tmp_path / 'deg.tif', RGB, WGS84)
    bounds = f'{NW[0]},{NW[1]},{NW[0] - 40 * DEGREES_PER_PX[1]},{NW[1] + 60 * DEGREES_PER_PX[0]}'
    goal = build_goal(_plan_args(tmp_path / 'deg.tif', bounds))
    assert (goal.georef.nw_lat, goal.georef.width_px, goal.georef.crs) == (NW[0], 60, '')
    png = tmp_path / 'plain.png'
    png.write_bytes(cv2.imencode('.png', RGB)[1].tobytes())
    with pytest.raises(SystemExit, match=r'INVALID_INPUT \(4\): .*plain.png has no '
                       r'geo-reference \(GeoTIFF tags, or a world file .*give --bounds'):
        build_goal(_plan_args(png))
    assert build_goal(_plan_args(png, bounds)).georef.height_px == 40
    (tmp_path / 'torn.tif').write_bytes(b'II*\x00' + bytes(100))
    with pytest.raises(SystemExit, match=r'BAD_IMAGE \(100\): .*not a readable TIFF'):
        build_goal(_plan_args(tmp_path / 'torn.tif'))
    lon_px, lat_px = DEGREES_PER_PX
    _world_file(tmp_path / 'plain.pgw', lon_px, 0.0, 0.0, -lat_px, NW[1], NW[0])
    assert build_goal(_plan_args(png)).georef.width_px == 0
    assert 'read as EPSG:4326 degrees' in capsys.readouterr().out
