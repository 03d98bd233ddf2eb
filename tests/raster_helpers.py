"""Georeferenced rasters written by rasterio for the tests, over the benchmark area."""
import numpy as np
import rasterio
from pyproj import Transformer

UTM16N = 'EPSG:32616'
WGS84 = 'EPSG:4326'
NW = (42.8845, -85.4235)  # lat, lon: the bundled example's north-west corner
DEGREES_PER_PX = (1.8e-5, 1.37e-5)  # lon, lat: about 1.5 m at 42.88 N


def utm_origin() -> tuple[float, float]:
    """(easting, northing) of NW in UTM zone 16N."""
    return Transformer.from_crs(WGS84, UTM16N, always_xy=True).transform(NW[1], NW[0])


def geotiff_transform(crs: str, pixel: float = 1.5) -> tuple[float, ...]:
    """GDAL GeoTransform of a north-up raster whose top-left corner is NW: `pixel` metres in
    UTM 16N, DEGREES_PER_PX in EPSG:4326."""
    if crs == UTM16N:
        east, north = utm_origin()
        return (east, pixel, 0.0, north, 0.0, -pixel)
    return (NW[1], DEGREES_PER_PX[0], 0.0, NW[0], 0.0, -DEGREES_PER_PX[1])


def write_geotiff(path, rgb: np.ndarray, crs: str = UTM16N, transform=None, **profile):
    """`rgb` (HxWx3 or HxW uint8) as a GeoTIFF; the GDAL GeoTransform written."""
    transform = tuple(transform or geotiff_transform(crs))
    bands = rgb[None] if rgb.ndim == 2 else np.moveaxis(rgb, -1, 0)
    with rasterio.open(path, 'w', driver='GTiff', width=rgb.shape[1], height=rgb.shape[0],
                       count=bands.shape[0], dtype=rgb.dtype, crs=crs,
                       transform=rasterio.Affine.from_gdal(*transform), **profile) as out:
        out.write(bands)
    return transform


def pyproj_latlon(crs: str, transform, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Pixel (x, y) -> (lat, lon) straight from the GeoTransform and pyproj, for comparison."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    t = transform
    lon, lat = Transformer.from_crs(crs, WGS84, always_xy=True).transform(
        t[0] + t[1] * x + t[2] * y, t[3] + t[4] * x + t[5] * y)
    return np.asarray(lat), np.asarray(lon)
