"""Obstacles given on the ground rather than found on a tile: polygons of (lat, lon) vertices
and circles, as an operator or another node reports them while a mission flies (the mission
node's `mission/replan`). Plain data in, (lat, lon) outlines out; no messages."""

import math
from typing import Sequence

from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.geo import LocalFrame

CIRCLE_VERTICES = 32
MAX_RADIUS_M = 50_000.0  # a circle larger than this covers more than any tile

Point = tuple[float, float]


def _invalid(message: str) -> PlanningError:
    return PlanningError(PlanningCode.INVALID_INPUT, message)


def outline_latlon(latitudes: Sequence[float], longitudes: Sequence[float], radius_m: float,
                   what: str = 'obstacle') -> list[Point]:
    """The (lat, lon) outline of an obstacle: three or more vertices are its polygon (radius
    0); one vertex with a radius is a circle (`circle_outline`). PlanningError(INVALID_INPUT)
    names what is wrong: no vertices, lists of different lengths, a coordinate not finite or
    off the globe, two vertices, a radius with a polygon or none with a centre."""
    if len(latitudes) != len(longitudes):
        raise _invalid(f'{what}: {len(latitudes)} latitudes but {len(longitudes)} longitudes')
    if not latitudes:
        raise _invalid(f'{what}: no vertices (a polygon needs 3 or more, a circle its centre '
                       'and radius_m)')
    points = [(float(lat), float(lon)) for lat, lon in zip(latitudes, longitudes)]
    for k, (lat, lon) in enumerate(points):
        if not (math.isfinite(lat) and math.isfinite(lon)
                and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise _invalid(f'{what}: vertex {k} ({lat}, {lon}) is not a WGS-84 position')
    radius = float(radius_m)
    if len(points) == 1:
        if not (math.isfinite(radius) and 0.0 < radius <= MAX_RADIUS_M):
            raise _invalid(f'{what}: a circle needs a radius_m in (0, {MAX_RADIUS_M:g}], got '
                           f'{radius}')
        return circle_outline(*points[0], radius)
    if radius != 0.0:
        raise _invalid(f'{what}: radius_m {radius} with {len(points)} vertices: a radius goes '
                       'with one vertex (a circle), a polygon has none')
    if len(points) < 3:
        raise _invalid(f'{what}: {len(points)} vertices: a polygon needs 3 or more')
    return points


def circle_outline(lat: float, lon: float, radius_m: float,
                   vertices: int = CIRCLE_VERTICES) -> list[Point]:
    """A regular polygon around the circle of `radius_m` about (lat, lon), its edges touching
    the circle (vertices at r / cos(pi / n)), so the whole circle lies inside it."""
    frame = LocalFrame(lat, lon)
    r = radius_m / math.cos(math.pi / vertices)
    angles = (2.0 * math.pi * k / vertices for k in range(vertices))
    return [frame.to_latlon(r * math.sin(a), r * math.cos(a)) for a in angles]


def contains(polygon: Sequence[Point], point: Point) -> bool:
    """Whether `point` lies inside `polygon` (even-odd rule, the grid's), in any one plane
    (pixels, or lat/lon over a tile's extent)."""
    x, y = point
    inside = False
    for (x0, y0), (x1, y1) in zip(polygon, list(polygon[1:]) + [polygon[0]]):
        if (y0 <= y < y1 or y1 <= y < y0) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside
