"""Pixel <-> WGS-84 <-> local ENU geometry, and true path lengths.

Pixels: x to the right, y down, origin at the tile's top-left corner (the north-west corner).
Two kinds of tile: `GeoReference`, linear in lat/lon between its corners (the benchmark's and the
papers' convention), and `AffineGeoReference`, a georeferenced raster's affine map into its CRS
(UTM, web mercator, EPSG:4326, ...), converted to WGS-84 by pyproj.
ENU: REP-103 `map` frame, x east, y north, metres, on the tangent plane of the WGS-84 ellipsoid at
the origin (home), height 0 on the ellipsoid.
Distances: WGS-84 geodesics via geographiclib (Karney's algorithm, accurate to nanometres).
"""

import functools
import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from geographiclib.geodesic import Geodesic
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from vlpa_planning.errors import PlanningCode, PlanningError

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
PAPERS_METRES_PER_DEGREE = 111320.0

_GEOD = Geodesic.WGS84


def _check_latlon(lat: float, lon: float, what: str) -> None:
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise PlanningError(PlanningCode.INVALID_INPUT, f'{what}: non-finite lat/lon')
    if not -90.0 <= lat <= 90.0 or not -180.0 <= lon <= 180.0:
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'{what}: lat {lat} / lon {lon} out of range')


@dataclass(frozen=True)
class GeoReference:
    """A tile whose pixel grid is linear in latitude and longitude."""

    nw_lat: float
    nw_lon: float
    se_lat: float
    se_lon: float
    width_px: int
    height_px: int

    def __post_init__(self):
        _check_latlon(self.nw_lat, self.nw_lon, 'GeoReference NW corner')
        _check_latlon(self.se_lat, self.se_lon, 'GeoReference SE corner')
        if self.width_px <= 0 or self.height_px <= 0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'tile size {self.width_px}x{self.height_px} px is not positive')
        if not self.nw_lat > self.se_lat:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'NW lat {self.nw_lat} must be north of SE lat {self.se_lat}')
        if not self.se_lon > self.nw_lon:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'SE lon {self.se_lon} must be east of NW lon {self.nw_lon}')

    def pixel_to_latlon(self, x: float, y: float) -> tuple[float, float]:
        """(x, y) pixels -> (lat, lon) degrees; extrapolates linearly outside the tile."""
        lon = self.nw_lon + (x / self.width_px) * (self.se_lon - self.nw_lon)
        lat = self.nw_lat - (y / self.height_px) * (self.nw_lat - self.se_lat)
        return lat, lon

    def latlon_to_pixel(self, lat: float, lon: float) -> tuple[float, float]:
        """(lat, lon) degrees -> (x, y) pixels, the exact inverse of `pixel_to_latlon`."""
        x = (lon - self.nw_lon) / (self.se_lon - self.nw_lon) * self.width_px
        y = (self.nw_lat - lat) / (self.nw_lat - self.se_lat) * self.height_px
        return x, y

    def metres_per_pixel(self) -> tuple[float, float]:
        """True (east, north) ground size of one pixel at the tile centre, metres (WGS-84)."""
        lat_c = 0.5 * (self.nw_lat + self.se_lat)
        lon_c = 0.5 * (self.nw_lon + self.se_lon)
        width_m = geodesic_distance_m(lat_c, self.nw_lon, lat_c, self.se_lon)
        height_m = geodesic_distance_m(self.nw_lat, lon_c, self.se_lat, lon_c)
        return width_m / self.width_px, height_m / self.height_px

    def contains_pixel(self, x: float, y: float) -> bool:
        """True when (x, y) lies on the tile: 0 <= x < width and 0 <= y < height."""
        return 0.0 <= x < self.width_px and 0.0 <= y < self.height_px

    def corners_latlon(self) -> tuple[tuple[float, float], ...]:
        """(lat, lon) of the NW, NE, SE, SW corners, in that order."""
        return ((self.nw_lat, self.nw_lon), (self.nw_lat, self.se_lon),
                (self.se_lat, self.se_lon), (self.se_lat, self.nw_lon))


@functools.lru_cache(maxsize=32)
def _to_from_wgs84(crs: str) -> tuple[Transformer, Transformer]:
    """(CRS -> WGS-84, WGS-84 -> CRS) transformers, easting or longitude first (pyproj's
    transformers are thread-safe)."""
    try:
        source = CRS.from_user_input(crs)
    except CRSError as exc:
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'CRS "{crs[:120]}" is not one pyproj reads: {exc}') from exc
    if not (source.is_geographic or source.is_projected):
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'CRS "{source.name}" is neither geographic nor projected')
    return (Transformer.from_crs(source, 'EPSG:4326', always_xy=True),
            Transformer.from_crs('EPSG:4326', source, always_xy=True))


_EDGE_SAMPLES = 64


@dataclass(frozen=True)
class AffineGeoReference:
    """A raster georeferenced by an affine map into a CRS (a GeoTIFF's or a world file's).

    `transform` is GDAL's GeoTransform: X = t0 + t1 * x + t2 * y, Y = t3 + t4 * x + t5 * y, in
    the CRS's units, X the easting (or longitude) whatever the CRS's axis order. `crs` is what
    pyproj reads: 'EPSG:32616', WKT, a PROJ string.
    """

    crs: str
    transform: tuple[float, float, float, float, float, float]
    width_px: int
    height_px: int

    def __post_init__(self):
        t = tuple(float(v) for v in self.transform)
        object.__setattr__(self, 'transform', t)
        if len(t) != 6 or not all(math.isfinite(v) for v in t):
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'transform {t} is not six finite numbers')
        if self.width_px <= 0 or self.height_px <= 0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'tile size {self.width_px}x{self.height_px} px is not positive')
        det = t[1] * t[5] - t[2] * t[4]
        if det == 0.0:
            raise PlanningError(PlanningCode.INVALID_INPUT, f'transform {t} is singular')
        object.__setattr__(self, '_inverse', (t[5] / det, -t[2] / det, -t[4] / det, t[1] / det))
        to_wgs84, from_wgs84 = _to_from_wgs84(self.crs)
        object.__setattr__(self, '_to_wgs84', to_wgs84)
        object.__setattr__(self, '_from_wgs84', from_wgs84)
        names = ('top-left', 'top-right', 'bottom-right', 'bottom-left')
        for (lat, lon), name in zip(self.corners_latlon(), names):
            _check_latlon(lat, lon, f'the {name} corner of the {self.crs[:40]} raster')

    def pixel_to_latlon(self, x: float, y: float) -> tuple[float, float]:
        """(x, y) pixels -> (lat, lon) degrees through the transform and the CRS."""
        t = self.transform
        lon, lat = self._to_wgs84.transform(t[0] + t[1] * x + t[2] * y,
                                            t[3] + t[4] * x + t[5] * y)
        return float(lat), float(lon)

    def latlon_to_pixel(self, lat: float, lon: float) -> tuple[float, float]:
        """(lat, lon) degrees -> (x, y) pixels, the inverse of `pixel_to_latlon`."""
        east, north = self._from_wgs84.transform(lon, lat)
        t, (a, b, c, d) = self.transform, self._inverse
        dx, dy = east - t[0], north - t[3]
        return float(a * dx + b * dy), float(c * dx + d * dy)

    def metres_per_pixel(self) -> tuple[float, float]:
        """True ground size of one pixel along x and along y, metres (WGS-84 geodesics across
        the tile through its centre; east and north for a north-up raster)."""
        w, h = self.width_px, self.height_px
        width_m = geodesic_distance_m(*self.pixel_to_latlon(0.0, 0.5 * h),
                                      *self.pixel_to_latlon(w, 0.5 * h))
        height_m = geodesic_distance_m(*self.pixel_to_latlon(0.5 * w, 0.0),
                                       *self.pixel_to_latlon(0.5 * w, h))
        return width_m / w, height_m / h

    def contains_pixel(self, x: float, y: float) -> bool:
        """True when (x, y) lies on the tile: 0 <= x < width and 0 <= y < height."""
        return 0.0 <= x < self.width_px and 0.0 <= y < self.height_px

    def corners_latlon(self) -> tuple[tuple[float, float], ...]:
        """(lat, lon) of the top-left, top-right, bottom-right, bottom-left pixel corners."""
        w, h = self.width_px, self.height_px
        return tuple(self.pixel_to_latlon(x, y) for x, y in ((0, 0), (w, 0), (w, h), (0, h)))

    def bounds_latlon(self) -> tuple[float, float, float, float]:
        """(north, west, south, east) degrees: the WGS-84 bounding box of the footprint, its
        edges sampled (in a projected CRS they are curves in lat/lon)."""
        s = np.linspace(0.0, 1.0, _EDGE_SAMPLES)
        w, h = self.width_px, self.height_px
        x = np.concatenate([s * w, np.full_like(s, w), s * w, np.zeros_like(s)])
        y = np.concatenate([np.zeros_like(s), s * h, np.full_like(s, h), s * h])
        t = self.transform
        lon, lat = self._to_wgs84.transform(t[0] + t[1] * x + t[2] * y,
                                            t[3] + t[4] * x + t[5] * y)
        return float(lat.max()), float(lon.min()), float(lat.min()), float(lon.max())


AnyGeoReference = GeoReference | AffineGeoReference


def corner_mismatch_px(georef, other) -> float:
    """How far apart two references of one image put it: the largest distance, in pixels,
    between a corner of `georef`'s pixel grid and the pixel `other` gives that corner's lat/lon.
    """
    w, h = georef.width_px, georef.height_px
    return max(math.hypot(*np.subtract(other.latlon_to_pixel(*georef.pixel_to_latlon(x, y)),
                                       (x, y)))
               for x, y in ((0, 0), (w, 0), (w, h), (0, h)))


def _ecef(lat: float, lon: float) -> tuple[float, float, float]:
    phi, lam = math.radians(lat), math.radians(lon)
    sin_phi = math.sin(phi)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sin_phi * sin_phi)
    return (n * math.cos(phi) * math.cos(lam), n * math.cos(phi) * math.sin(lam),
            n * (1.0 - WGS84_E2) * sin_phi)


@dataclass(frozen=True)
class LocalFrame:
    """East-north tangent plane at (lat0, lon0), height 0 on the WGS-84 ellipsoid.

    `to_enu` projects a point of the ellipsoid orthogonally onto the tangent plane; `to_latlon`
    is its exact inverse (Newton iterations on the forward map, converged to < 1 um).
    """

    lat0: float
    lon0: float

    def __post_init__(self):
        _check_latlon(self.lat0, self.lon0, 'LocalFrame origin')

    def to_enu(self, lat: float, lon: float) -> tuple[float, float]:
        """(lat, lon) degrees -> (east, north) metres in this frame."""
        x0, y0, z0 = _ecef(self.lat0, self.lon0)
        x, y, z = _ecef(lat, lon)
        dx, dy, dz = x - x0, y - y0, z - z0
        phi, lam = math.radians(self.lat0), math.radians(self.lon0)
        sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
        east = -sl * dx + cl * dy
        north = -sp * cl * dx - sp * sl * dy + cp * dz
        return east, north

    def to_latlon(self, east: float, north: float) -> tuple[float, float]:
        """(east, north) metres -> (lat, lon) degrees, inverse of `to_enu`."""
        lat, lon = self.lat0, self.lon0
        for _ in range(10):
            e, n = self.to_enu(lat, lon)
            de, dn = east - e, north - n
            if abs(de) < 1e-7 and abs(dn) < 1e-7:
                break
            m_lat, m_lon = _metres_per_degree(lat)
            lat += dn / m_lat
            lon += de / m_lon
        return lat, lon


def _metres_per_degree(lat: float) -> tuple[float, float]:
    """Meridional and parallel metres per degree at `lat` on WGS-84."""
    s = math.sin(math.radians(lat))
    w = math.sqrt(1.0 - WGS84_E2 * s * s)
    m = WGS84_A * (1.0 - WGS84_E2) / (w ** 3)
    n = WGS84_A / w
    return math.radians(1.0) * m, math.radians(1.0) * n * math.cos(math.radians(lat))


def scale_spread(georef: AnyGeoReference) -> float:
    """How far the true ground size of a pixel, east and south, strays anywhere on the image
    (sampled at its corners, edge middles and centre) from `metres_per_pixel()`, the one size
    the grid's lengths use, as a fraction: they are within this of the true lengths. UTM over
    12 km: 2e-5; lat/lon over 12 km north-south at 45 deg: about 1e-3."""
    w, h = georef.width_px, georef.height_px
    size = georef.metres_per_pixel()
    spread = 0.0
    for fx in (0.0, 0.5, 1.0):
        for fy in (0.0, 0.5, 1.0):
            x, y = fx * w, fy * h
            for axis, (dx, dy) in enumerate(((1.0, 0.0), (0.0, 1.0))):
                step = 0.01 * (w if dx else h)
                x0, y0 = min(x, w - step * dx), min(y, h - step * dy)
                here = geodesic_distance_m(*georef.pixel_to_latlon(x0, y0),
                                           *georef.pixel_to_latlon(x0 + step * dx,
                                                                   y0 + step * dy)) / step
                spread = max(spread, abs(here / size[axis] - 1.0))
    return spread


def geodesic_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """True WGS-84 geodesic distance, metres."""
    return _GEOD.Inverse(lat1, lon1, lat2, lon2, Geodesic.DISTANCE)['s12']


def path_length_m(latlons: Iterable[Sequence[float]], closed: bool = False) -> float:
    """Sum of WGS-84 geodesic legs over (lat, lon) points; `closed` adds the leg to the start."""
    pts = [(float(p[0]), float(p[1])) for p in latlons]
    if closed and len(pts) > 1:
        pts.append(pts[0])
    return sum(geodesic_distance_m(a[0], a[1], b[0], b[1]) for a, b in zip(pts, pts[1:]))


def papers_projection_length_m(latlons: Iterable[Sequence[float]]) -> float:
    """Open path length as the UAV-VLA/VLPA* papers score it (for comparison only).

    Each point goes to X = lon * 111320 * cos(lat), Y = lat * 111320 with its own latitude, then
    plain Euclidean legs are summed. Not a true distance (north-south legs come out ~1.4x long).
    """
    xy = [(float(p[1]) * PAPERS_METRES_PER_DEGREE * math.cos(math.radians(float(p[0]))),
           float(p[0]) * PAPERS_METRES_PER_DEGREE) for p in latlons]
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(xy, xy[1:]))
