"""The obstacles of a mission as fence exclusion zones, and its rally point.

Pure geometry, no I/O. Positions are WGS-84 degrees. The geometry runs in a plane linear in
latitude and longitude (metres east and north of the first obstacle's first vertex, scaled by
the cosine of its latitude), so a polygon that holds another in that plane holds it in lat/lon
too, whatever the scale: fence edges join their vertices straight in lat/lon.

An obstacle with an outline (three or more vertices) becomes an exclusion polygon; one known
only as a point becomes an exclusion circle of the planner's obstacle radius. An outline of more
than `max_vertices` vertices is simplified outward (simplify_outward): every step only adds area,
so the zone still covers the whole obstacle, and no step may reach the mission's flight path.
Where that stops above `max_vertices`, the zone keeps more vertices and a warning says so; a
mission whose flight path enters an obstacle's own outline is refused (LIMIT_VIOLATION): with
the fence on board the vehicle would breach it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import BridgeCode, BridgeError
from .mission import (MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_GLOBAL,
                      MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                      MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_TERRAIN_ALT,
                      MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, FenceCircle, Geofence, Mission,
                      RallyPoint)

_EARTH_RADIUS_M = 6371008.8
_POSITION_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_TERRAIN_ALT,
                    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
MIN_VERTICES = 3

Point = tuple[float, float]


@dataclass(frozen=True)
class Obstacle:
    """An obstacle of the route: its outline as (lat, lon) vertices (three or more), or, known
    only as a point, its centre and the radius the planner gives such obstacles."""

    label: str
    outline: tuple[Point, ...] = ()
    centre: Point = (0.0, 0.0)
    radius_m: float = 0.0


@dataclass(frozen=True)
class Exclusions:
    """The exclusion zones, one per obstacle in order (less those left off the vehicle's fence,
    which a warning counts), and what to warn about."""

    zones: tuple[Geofence | FenceCircle, ...]
    warnings: tuple[str, ...] = ()


class _Plane:
    """(lat, lon) <-> (x east, y north) metres, linear in lat/lon."""

    def __init__(self, lat0: float, lon0: float):
        self.lat0, self.lon0 = lat0, lon0
        self.k_lat = math.radians(_EARTH_RADIUS_M)
        self.k_lon = self.k_lat * math.cos(math.radians(lat0))

    def xy(self, lat: float, lon: float) -> Point:
        return (lon - self.lon0) * self.k_lon, (lat - self.lat0) * self.k_lat

    def latlon(self, x: float, y: float) -> Point:
        return self.lat0 + y / self.k_lat, self.lon0 + x / self.k_lon


# ---- plane geometry ------------------------------------------------------------------------

def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _area2(polygon: Sequence[Point]) -> float:
    """Twice the signed area: positive when counter-clockwise."""
    return sum(a[0] * b[1] - b[0] * a[1]
               for a, b in zip(polygon, list(polygon[1:]) + [polygon[0]]))


def _on_segment(p: Point, a: Point, b: Point) -> bool:
    return (min(a[0], b[0]) <= p[0] <= max(a[0], b[0])
            and min(a[1], b[1]) <= p[1] <= max(a[1], b[1]))


def _segments_meet(p1: Point, p2: Point, q1: Point, q2: Point) -> bool:
    """Whether the closed segments p1-p2 and q1-q2 share a point."""
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return ((d1 == 0 and _on_segment(p1, q1, q2)) or (d2 == 0 and _on_segment(p2, q1, q2))
            or (d3 == 0 and _on_segment(q1, p1, p2)) or (d4 == 0 and _on_segment(q2, p1, p2)))


def _inside(p: Point, polygon: Sequence[Point]) -> bool:
    """Whether p lies inside the polygon (even-odd rule; its boundary counts as inside)."""
    inside = False
    for a, b in zip(polygon, list(polygon[1:]) + [polygon[0]]):
        if _cross(a, b, p) == 0 and _on_segment(p, a, b):
            return True
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if p[0] < x:
                inside = not inside
    return inside


def _distance_to_segment(p: Point, a: Point, b: Point) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy)
                                              / length2))
    return math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy)


def _edges(polygon: Sequence[Point]):
    return zip(polygon, list(polygon[1:]) + [polygon[0]])


def _segment_meets_polygon(a: Point, b: Point, polygon: Sequence[Point]) -> bool:
    return _inside(a, polygon) or _inside(b, polygon) or \
        any(_segments_meet(a, b, p, q) for p, q in _edges(polygon))


def _ring_meets_polygon(centre: Point, radius: float, polygon: Sequence[Point]) -> bool:
    """Whether the circle line (an orbit) reaches the polygon, or lies inside it."""
    if _inside((centre[0] + radius, centre[1]), polygon):
        return True
    return any(_distance_to_segment(centre, p, q) <= radius
               <= max(math.dist(centre, p), math.dist(centre, q)) for p, q in _edges(polygon))


class _Flight:
    """What the vehicle flies, in the plane: legs (a, b, what) and orbit circles. Only the legs
    and rings whose bounding boxes reach a shape's are tested against it, so an area's far
    obstacles cost a box test each."""

    def __init__(self, legs: tuple[tuple[Point, Point, str], ...],
                 rings: tuple[tuple[Point, float, str], ...]):
        self.legs, self.rings = legs, rings
        ends = np.array([(a, b) for a, b, _ in legs], np.float64).reshape(-1, 2, 2)
        self._leg_boxes = np.concatenate([ends.min(axis=1), ends.max(axis=1)], axis=1)
        centres = np.array([c for c, _, _ in rings], np.float64).reshape(-1, 2)
        radii = np.array([r for _, r, _ in rings], np.float64)[:, None]
        self._ring_boxes = np.concatenate([centres - radii, centres + radii], axis=1)
        self._ends, self._centres, self._radii = ends, centres, radii[:, 0]

    @staticmethod
    def _near(boxes: np.ndarray, low, high) -> np.ndarray:
        return np.flatnonzero((boxes[:, 0] <= high[0]) & (boxes[:, 2] >= low[0])
                              & (boxes[:, 1] <= high[1]) & (boxes[:, 3] >= low[1]))

    def meets_polygon(self, polygon: Sequence[Point]) -> str | None:
        low, high = np.min(polygon, axis=0), np.max(polygon, axis=0)
        for k in self._near(self._leg_boxes, low, high):
            a, b, what = self.legs[k]
            if _segment_meets_polygon(a, b, polygon):
                return what
        for k in self._near(self._ring_boxes, low, high):
            centre, radius, what = self.rings[k]
            if _ring_meets_polygon(centre, radius, polygon):
                return what
        return None

    def meets_circle(self, centre: Point, radius: float) -> str | None:
        low, high = np.subtract(centre, radius), np.add(centre, radius)
        for k in self._near(self._leg_boxes, low, high):
            a, b, what = self.legs[k]
            if _distance_to_segment(centre, a, b) <= radius:
                return what
        for k in self._near(self._ring_boxes, low, high):
            c, r, what = self.rings[k]
            d = math.dist(c, centre)
            if d <= radius + r and d + radius >= r:
                return what
        return None

    def distance(self, points: np.ndarray) -> float:
        """The least distance from any of `points` (N x 2) to a leg or an orbit's circle."""
        a, b = self._ends[:, 0][None], self._ends[:, 1][None]
        p = points[:, None, :]
        span = b - a
        length2 = (span ** 2).sum(-1)
        t = np.clip(((p - a) * span).sum(-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        legs = np.sqrt(((p - a - t[..., None] * span) ** 2).sum(-1)).min()
        if not len(self._radii):
            return float(legs)
        rings = np.abs(np.sqrt(((p - self._centres[None]) ** 2).sum(-1)) - self._radii).min()
        return float(min(legs, rings))


def _flight(mission: Mission, plane: _Plane, first_leg: bool) -> _Flight:
    """The mission's legs between its positions in order (home first; RTL flies back home)
    and its orbits, named by waypoints rows (home row 0). first_leg False: the leg from the
    take-off to row 2 is not flown (a mission re-planned in flight goes on from row 2)."""
    home = plane.xy(mission.home_lat, mission.home_lon)
    legs, rings = [], []
    at, row_at = home, 0
    for row, item in enumerate(mission.items, start=1):
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            point = home
        elif item.frame in _POSITION_FRAMES:
            point = plane.xy(item.lat, item.lon)
        else:
            continue
        if point != at and (first_leg or row_at != 1):
            legs.append((at, point, f'the leg from row {row_at} to row {row}'))
        if item.command == MAV_CMD_NAV_LOITER_TURNS and item.params[2] != 0:
            rings.append((point, abs(item.params[2]), f'the orbit of row {row}'))
        at, row_at = point, row
    if not legs:
        legs.append((at, at, f'row {row_at}'))
    return _Flight(tuple(legs), tuple(rings))


# ---- outward simplification ----------------------------------------------------------------

def _triangle_clear(triangle: Sequence[Point], polygon: Sequence[Point], skip: set[int],
                    flight: _Flight) -> bool:
    """Whether adding `triangle` to the polygon keeps it simple and off the flight path: no
    other vertex of the polygon in it, and the flight does not reach it."""
    if any(i not in skip and _inside(p, triangle) for i, p in enumerate(polygon)):
        return False
    return flight.meets_polygon(triangle) is None


def _new_edges_clear(edges, polygon: Sequence[Point]) -> bool:
    """Whether each new edge (a, b, ignored) crosses no edge of the polygon but those it
    replaces or shares a vertex with: `ignored` holds their indices (edge e runs from vertex e
    to vertex e + 1)."""
    n = len(polygon)
    return not any(_segments_meet(a, b, polygon[e], polygon[(e + 1) % n])
                   for a, b, ignored in edges for e in range(n) if e not in ignored)


def _steps(polygon: list[Point]):
    """Every step that grows the polygon by one fewer vertex, as (added area, new polygon,
    triangle added, vertices on it, new edges): a reflex (or straight) vertex dropped, or a
    convex edge replaced by the meeting point of its neighbours' lines."""
    n = len(polygon)
    xs, ys = [p[0] for p in polygon], [p[1] for p in polygon]
    # a meeting point farther out than the polygon is wide: lines all but parallel
    reach = math.hypot(max(xs) - min(xs), max(ys) - min(ys))
    for i in range(n):
        a, v, b = polygon[i - 1], polygon[i], polygon[(i + 1) % n]
        turn = _cross(a, v, b)
        if turn <= 0:   # counter-clockwise polygon: a right turn, dropping v only adds area
            yield (-turn / 2, polygon[:i] + polygon[i + 1:], (a, v, b),
                   {(i - 1) % n, i, (i + 1) % n},
                   [(a, b, {(i - 2) % n, (i - 1) % n, i, (i + 1) % n})])
            continue
        j = (i + 1) % n
        c, d = b, polygon[(i + 2) % n]
        if n < 4 or _cross(v, c, d) <= 0:
            continue
        # the lines a->v and d->c meet beyond v and beyond c: p replaces v and c
        ux, uy = v[0] - a[0], v[1] - a[1]
        wx, wy = c[0] - d[0], c[1] - d[1]
        denominator = ux * wy - uy * wx
        if denominator == 0:
            continue
        s = ((c[0] - v[0]) * wy - (c[1] - v[1]) * wx) / denominator
        t = ((c[0] - v[0]) * uy - (c[1] - v[1]) * ux) / denominator
        if s <= 0 or t <= 0 or s * math.hypot(ux, uy) > reach:
            continue
        p = (v[0] + s * ux, v[1] + s * uy)
        rest = [q for k, q in enumerate(polygon) if k not in (i, j)]
        at = i if j > i else i - 1
        yield (abs(_cross(v, p, c)) / 2, rest[:at] + [p] + rest[at:], (v, p, c),
               {(i - 1) % n, i, j, (i + 2) % n},
               [(a, p, {(i - 2) % n, (i - 1) % n, i}), (p, d, {i, j, (j + 1) % n})])


def simplify_outward(polygon: Sequence[Point], max_vertices: int,
                     flight: _Flight) -> list[Point]:
    """The polygon grown step by step (the step adding least area first) until it has at most
    `max_vertices` vertices, each step keeping it simple, covering the one before and off the
    flight path; it stops above max_vertices when no such step is left."""
    current = list(polygon)
    if _area2(current) < 0:
        current.reverse()
    while len(current) > max(max_vertices, MIN_VERTICES):
        for _cost, grown, triangle, touched, edges in sorted(_steps(current),
                                                             key=lambda step: step[0]):
            if _new_edges_clear(edges, current) and \
                    _triangle_clear(triangle, current, touched, flight):
                current = grown
                break
        else:
            break
    return current


# ---- zones of a mission --------------------------------------------------------------------

def _name(k: int, obstacle: Obstacle) -> str:
    return f'obstacle {k} ({obstacle.label or "obstacle"})'


def _clean(outline: Sequence[Point]) -> list[Point]:
    """The outline without repeated vertices (consecutive, or the last closing on the first)."""
    points = []
    for p in outline:
        if not points or p != points[-1]:
            points.append(p)
    while len(points) > 1 and points[-1] == points[0]:
        points.pop()
    return points


def exclusion_zones(obstacles: Sequence[Obstacle], mission: Mission, max_vertices: int, *,
                    max_items: int | None = None, inclusion_items: int = 0,
                    first_leg: bool = True) -> Exclusions:
    """An exclusion zone per obstacle for `mission` (module docstring). `max_items`: the most
    fence items the vehicle keeps, the `inclusion_items` of the inclusion fence included; while
    the zones need more, their vertex cap is lowered, down to 3, and past that the zones
    farthest from the flight path are left off, with a warning. Raises BridgeError:
    INVALID_INPUT for a bad obstacle or cap, LIMIT_VIOLATION when the flight path enters an
    obstacle."""
    if max_vertices < MIN_VERTICES:
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'fence_max_vertices must be at least {MIN_VERTICES}, got '
                          f'{max_vertices}')
    if not obstacles:
        return Exclusions(())
    first = obstacles[0].outline[0] if obstacles[0].outline else obstacles[0].centre
    plane = _Plane(*first)
    flight = _flight(mission, plane, first_leg)
    outlines: dict[int, list[Point]] = {}   # in the plane
    kept: dict[int, tuple[Point, ...]] = {}   # in lat/lon, for outlines within the cap
    circles: dict[int, FenceCircle] = {}
    for k, obstacle in enumerate(obstacles):
        points = _clean(obstacle.outline)
        if any(not (math.isfinite(lat) and math.isfinite(lon)) for lat, lon in points) \
                or not (math.isfinite(obstacle.radius_m) and obstacle.radius_m >= 0):
            raise BridgeError(BridgeCode.INVALID_INPUT, f'{_name(k, obstacle)}: coordinates '
                              'and radius must be finite')
        if len(points) >= MIN_VERTICES:
            kept[k] = tuple(points)
            outlines[k] = [plane.xy(*p) for p in points]
            crossed = flight.meets_polygon(outlines[k])
        elif obstacle.radius_m > 0:
            # whole metres, rounded up: ArduPilot may store a whole radius as an integer
            circle = FenceCircle(*obstacle.centre, float(math.ceil(obstacle.radius_m)))
            circles[k] = circle
            crossed = flight.meets_circle(plane.xy(circle.lat, circle.lon), circle.radius_m)
        else:
            raise BridgeError(BridgeCode.INVALID_INPUT, f'{_name(k, obstacle)}: neither an '
                              'outline of 3 vertices nor a radius')
        if crossed is not None:
            raise BridgeError(BridgeCode.LIMIT_VIOLATION,
                              f'{crossed} enters {_name(k, obstacle)}: a vehicle holding '
                              'its exclusion fence would breach it; re-plan the route, or set '
                              'upload_fence false')
    # more zones than the vehicle keeps even at 3 vertices: the farthest are left off first
    left_off = set()
    if max_items is not None:
        floor = {k: MIN_VERTICES for k in outlines} | {k: 1 for k in circles}
        excess = inclusion_items + sum(floor.values()) - max_items
        if excess > 0:
            left_off = _left_off(outlines, circles, plane, flight, excess, floor)
    kept_outlines = {k: p for k, p in outlines.items() if k not in left_off}
    kept_circles = {k: c for k, c in circles.items() if k not in left_off}
    cap, polygons = max_vertices, kept_outlines
    while True:
        # the greedy steps to cap - 1 go through those to cap: go on from there
        polygons = {k: simplify_outward(points, cap, flight) if len(points) > cap else points
                    for k, points in polygons.items()}
        total = inclusion_items + len(kept_circles) + sum(len(p) for p in polygons.values())
        if max_items is None or total <= max_items or cap == MIN_VERTICES:
            break
        cap -= 1
    zones, warnings = [], []
    if max_items is not None and total > max_items:   # zones that could not shrink to 3
        left_off |= _left_off(polygons, kept_circles, plane, flight, total - max_items)
    if left_off:
        warnings.append(f'{len(left_off)} of {len(outlines) + len(circles)} obstacles, the '
                        'farthest from the flight path, are left off the on-board fence: the '
                        f'vehicle keeps {max_items} fence items (fence_max_items); the route '
                        'avoids them all the same')
    for k, obstacle in enumerate(obstacles):
        if k in left_off:
            continue
        if k in circles:
            zones.append(circles[k])
        elif polygons[k] is outlines[k]:
            zones.append(Geofence(kept[k], inclusion=False))
        else:
            points = polygons[k]
            if len(points) > cap:
                warnings.append(f'{_name(k, obstacle)}: its exclusion zone keeps {len(points)} '
                                f'vertices, over the cap of {cap}: growing it further would '
                                'reach the flight path')
            zones.append(Geofence(tuple(plane.latlon(*p) for p in points), inclusion=False))
    return Exclusions(tuple(zones), tuple(warnings))


def _left_off(polygons: dict, circles: dict, plane: _Plane, flight: _Flight,
              excess: int, sizes: dict | None = None) -> set[int]:
    """The zones to leave off a fence `excess` items too long: the farthest from the flight
    path first (distance of their nearest vertex or circle edge). `sizes`: the items each
    zone takes (default: its vertices, a circle one)."""
    def distance(k: int) -> float:
        if k in circles:
            centre = plane.xy(circles[k].lat, circles[k].lon)
            return flight.distance(np.array([centre])) - circles[k].radius_m
        return flight.distance(np.asarray(polygons[k], np.float64))
    size = sizes or {k: 1 for k in circles} | {k: len(p) for k, p in polygons.items()}
    dropped, freed = set(), 0
    for k in sorted(size, key=distance, reverse=True):
        if freed >= excess:
            break
        dropped.add(k)
        freed += size[k]
    return dropped


def rally_at_home(mission: Mission, height_m: float) -> RallyPoint:
    """The rally point of a mission: its home, reached at `height_m` above home.

    An autopilot's RTL may fly to a rally point instead of home and land there (ArduPilot
    Copter flies to the nearest rally point, or home with RALLY_INCL_HOME); nothing in a tile
    says where else landing is safe (obstacles are what was asked about, not all there is),
    so home, the spot the operator chose for take-off, is the only one."""
    return RallyPoint(mission.home_lat, mission.home_lon, float(round(height_m)))
