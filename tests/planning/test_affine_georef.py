"""AffineGeoReference (a raster's transform and CRS) against pyproj used directly, and its
GeoReference message both ways."""
import math

import numpy as np
import pytest
from pyproj import Proj

from raster_helpers import DEGREES_PER_PX, NW, UTM16N, WGS84, geotiff_transform, pyproj_latlon
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.geo import (AffineGeoReference, GeoReference, corner_mismatch_px,
                               geodesic_distance_m, scale_spread)

RNG = np.random.default_rng(7)
PIXELS = RNG.uniform(-50.0, 650.0, size=(200, 2))  # on the tile and somewhat beyond


@pytest.mark.parametrize('crs', [UTM16N, WGS84])
def test_pixels_to_latlon_and_back_match_pyproj(crs):
    transform = geotiff_transform(crs)
    georef = AffineGeoReference(crs, transform, 600, 400)
    lat, lon = pyproj_latlon(crs, transform, PIXELS[:, 0], PIXELS[:, 1])
    for (x, y), want in zip(PIXELS, zip(lat, lon)):
        got = georef.pixel_to_latlon(x, y)
        assert got == pytest.approx(want, abs=1e-11)
        assert georef.latlon_to_pixel(*got) == pytest.approx((x, y), abs=1e-6)
    assert georef.pixel_to_latlon(0.0, 0.0) == pytest.approx(NW, abs=1e-9)


def test_a_rotated_raster_round_trips():
    east, north = geotiff_transform(UTM16N)[0], geotiff_transform(UTM16N)[3]
    c, s = 1.5 * math.cos(math.radians(30)), 1.5 * math.sin(math.radians(30))
    transform = (east, c, s, north, s, -c)
    georef = AffineGeoReference(UTM16N, transform, 300, 200)
    lat, lon = pyproj_latlon(UTM16N, transform, PIXELS[:, 0], PIXELS[:, 1])
    for (x, y), want in zip(PIXELS, zip(lat, lon)):
        assert georef.pixel_to_latlon(x, y) == pytest.approx(want, abs=1e-11)
        assert georef.latlon_to_pixel(*want) == pytest.approx((x, y), abs=1e-6)


def test_in_degrees_the_affine_kind_is_the_corner_kind():
    georef = AffineGeoReference(WGS84, geotiff_transform(WGS84), 600, 400)
    corners = GeoReference(NW[0], NW[1], NW[0] - 400 * DEGREES_PER_PX[1],
                           NW[1] + 600 * DEGREES_PER_PX[0], 600, 400)
    for x, y in PIXELS:
        assert georef.pixel_to_latlon(x, y) == pytest.approx(corners.pixel_to_latlon(x, y),
                                                             abs=1e-12)
    assert georef.metres_per_pixel() == pytest.approx(corners.metres_per_pixel(), rel=1e-12)
    assert corner_mismatch_px(georef, corners) < 1e-6


def test_a_linear_latlon_interpolation_is_wrong_at_area_scale_in_utm():
    """A 20 km UTM area: its grid turns ~1.1 degrees from the meridians here (convergence), so
    lat/lon interpolated between its top-left and bottom-right corners puts the top-right
    corner ~600 m off."""
    area = AffineGeoReference(UTM16N, geotiff_transform(UTM16N, pixel=10.0), 2000, 2000)
    (nw_lat, nw_lon), (se_lat, se_lon) = area.pixel_to_latlon(0, 0), \
        area.pixel_to_latlon(2000, 2000)
    linear = GeoReference(nw_lat, nw_lon, se_lat, se_lon, 2000, 2000)
    error_m = geodesic_distance_m(*area.pixel_to_latlon(2000, 0),
                                  *linear.pixel_to_latlon(2000, 0))
    assert 400.0 < error_m < 800.0
    assert corner_mismatch_px(area, linear) > 30.0


def test_metres_per_pixel_is_ground_length_through_the_scale_factor():
    """A UTM metre is 1/k ground metres (k: the point scale factor pyproj reports)."""
    georef = AffineGeoReference(UTM16N, geotiff_transform(UTM16N, pixel=1.5), 600, 400)
    lat, lon = georef.pixel_to_latlon(300, 200)
    k = Proj(UTM16N).get_factors(lon, lat).meridional_scale
    assert georef.metres_per_pixel() == pytest.approx((1.5 / k, 1.5 / k), rel=2e-6)


def test_bounds_hold_the_whole_footprint():
    transform = geotiff_transform(UTM16N, pixel=10.0)
    georef = AffineGeoReference(UTM16N, transform, 2000, 1500)
    north, west, south, east = georef.bounds_latlon()
    lat, lon = pyproj_latlon(UTM16N, transform, RNG.uniform(0, 2000, 5000),
                             RNG.uniform(0, 1500, 5000))
    assert south <= lat.min() and lat.max() <= north
    assert west <= lon.min() and lon.max() <= east
    assert all(south <= la <= north and west <= lo <= east for la, lo in georef.corners_latlon())


def test_the_message_carries_crs_and_transform_and_the_bounding_box():
    pytest.importorskip('vlpa_interfaces')
    from vlpa_planning.conversions import georef_from_msg, georef_to_msg
    georef = AffineGeoReference(UTM16N, geotiff_transform(UTM16N), 600, 400)
    msg = georef_to_msg(georef)
    assert msg.crs == UTM16N and msg.transform.tolist() == list(georef.transform)
    assert (msg.nw_lat, msg.nw_lon, msg.se_lat, msg.se_lon) == georef.bounds_latlon()
    assert georef_from_msg(msg) == georef
    corners = GeoReference(42.8845, -85.4235, 42.8775, -85.4143, 512, 512)
    corner_msg = georef_to_msg(corners)
    assert corner_msg.crs == '' and georef_from_msg(corner_msg) == corners


@pytest.mark.parametrize('crs, transform, size, says', [
    ('EPSG:999999', geotiff_transform(UTM16N), (10, 10), 'not one pyproj reads'),
    ('EPSG:4978', geotiff_transform(UTM16N), (10, 10), 'neither geographic nor projected'),
    (WGS84, geotiff_transform(UTM16N), (10, 10), 'out of range'),
    (UTM16N, (500000.0, 1.0, 2.0, 4e6, 2.0, 4.0), (10, 10), 'singular'),
    (UTM16N, (math.nan, 1.0, 0.0, 4e6, 0.0, -1.0), (10, 10), 'six finite numbers'),
    (UTM16N, geotiff_transform(UTM16N), (0, 10), 'not positive'),
])
def test_bad_references_are_invalid_input(crs, transform, size, says):
    with pytest.raises(PlanningError) as caught:
        AffineGeoReference(crs, transform, *size)
    assert caught.value.code == PlanningCode.INVALID_INPUT and says in caught.value.message


@pytest.mark.parametrize('crs', [UTM16N, WGS84])
def test_scale_spread_bounds_the_grid_lengths_error(crs):
    """Lengths at the image centre's pixel size are within scale_spread of the geodesics,
    anywhere on an 8192 px (12 km) area; in lat/lon that error is 50x UTM's."""
    georef = AffineGeoReference(crs, geotiff_transform(crs), 8192, 8192)
    spread = scale_spread(georef)
    mx, my = georef.metres_per_pixel()
    ends = RNG.uniform(0.0, 8192.0, size=(300, 2, 2))
    errors = [abs(math.hypot((b[0] - a[0]) * mx, (b[1] - a[1]) * my)
                  / geodesic_distance_m(*georef.pixel_to_latlon(*a),
                                        *georef.pixel_to_latlon(*b)) - 1.0)
              for a, b in ends]
    assert max(errors) <= spread * 1.01
    assert max(errors) > 0.3 * spread  # a bound, not a number far above the error
    assert (spread < 1e-4) == (crs == UTM16N)
