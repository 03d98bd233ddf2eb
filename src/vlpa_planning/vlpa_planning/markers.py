"""A refined route as RViz markers (visualization_msgs/MarkerArray in `map`, origin at home).

Namespaces: `targets` (a sphere per visited target, in its sortie's colour, and its visiting
number above it), `sorties` (each flight's path, home to home, in its own colour: the `path`
topic carries only the first), `orbits` (the fly-around circle of each target), `obstacles`
(each obstacle's outline, or a circle of the point radius where only a point is known),
`fence` (the tile bounds, home's included, which the .plan's geofence also uses) and `home`.
The first marker deletes every earlier one, so RViz shows one mission at a time.
"""
import math

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray
from vlpa_interfaces.msg import Route

from vlpa_planning.conversions import MAP_FRAME, orbit_radii, region_of, sortie_path, sortie_ranges
from vlpa_planning.geo import AnyGeoReference, LocalFrame

_TARGET = ColorRGBA(r=1.0, g=0.55, b=0.0, a=1.0)
_ORBIT = ColorRGBA(r=1.0, g=0.85, b=0.2, a=0.9)
_OBSTACLE = ColorRGBA(r=0.1, g=0.4, b=1.0, a=1.0)
_FENCE = ColorRGBA(r=1.0, g=0.1, b=0.1, a=0.8)
_HOME = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0)
_WHITE = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
# Sortie k's colour, cycling (route.png's order): the first is a single flight's.
SORTIE_COLOURS = tuple(ColorRGBA(r=r, g=g, b=b, a=1.0) for r, g, b in (
    (0.9, 0.3, 1.0), (0.0, 0.8, 1.0), (0.0, 1.0, 0.6), (0.3, 0.85, 0.3), (0.25, 0.35, 1.0),
    (0.9, 0.9, 0.0), (1.0, 0.45, 0.7), (1.0, 0.15, 0.15)))
_CIRCLE_SEGMENTS = 36


def route_markers(route: Route, georef: AnyGeoReference, obstacle_radius_px: float,
                  stamp) -> MarkerArray:
    """Markers of a successfully refined `route` (its path's z is the cruise height)."""
    frame = LocalFrame(route.home.latitude, route.home.longitude)

    def enu(x_px: float, y_px: float, z: float = 0.0) -> Point:
        east, north = frame.to_enu(*georef.pixel_to_latlon(x_px, y_px))
        return Point(x=east, y=north, z=z)

    height = route.path.poses[0].pose.position.z if route.path.poses else 0.0
    m_per_px = georef.metres_per_pixel()
    size = max(2.0, 0.01 * max(m_per_px[0] * georef.width_px, m_per_px[1] * georef.height_px))
    markers = [Marker(action=Marker.DELETEALL)]

    def add(ns: str, kind: int, colour: ColorRGBA, **fields) -> Marker:
        marker = Marker(ns=ns, id=sum(m.ns == ns for m in markers), type=kind,
                        action=Marker.ADD, color=colour, **fields)
        marker.header.frame_id = MAP_FRAME
        marker.header.stamp = stamp
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = size
        markers.append(marker)
        return marker

    radii = orbit_radii(route)
    sortie_of = [k for k, (first, end) in enumerate(sortie_ranges(route))
                 for _ in range(first, end)]
    for k in range(len(sortie_ranges(route))):
        poses, _targets = sortie_path(route, k)
        add('sorties', Marker.LINE_STRIP, SORTIE_COLOURS[k % len(SORTIE_COLOURS)],
            points=[p.pose.position for p in poses]).scale.x = 0.3 * size
    for number, pose_index in enumerate(route.target_pose_index, start=1):
        centre = route.path.poses[pose_index].pose.position
        colour = SORTIE_COLOURS[sortie_of[number - 1] % len(SORTIE_COLOURS)] \
            if len(route.sortie_starts) > 1 else _TARGET
        add('targets', Marker.SPHERE, colour).pose.position = centre
        label = add('targets', Marker.TEXT_VIEW_FACING, _WHITE, text=str(number))
        label.pose.position = Point(x=centre.x, y=centre.y, z=centre.z + 2.0 * size)
        radius = radii[number - 1]
        if radius > 0:
            add('orbits', Marker.LINE_STRIP, _ORBIT,
                points=_circle(centre.x, centre.y, centre.z, radius)).scale.x = 0.3 * size
    for obstacle in route.obstacles:
        outline = region_of(obstacle)
        if outline:
            points = [enu(x, y) for x, y in outline + outline[:1]]
        else:
            centre = enu(obstacle.x, obstacle.y)
            radius_m = obstacle_radius_px * m_per_px[0]
            points = _circle(centre.x, centre.y, 0.0, radius_m)
        add('obstacles', Marker.LINE_STRIP, _OBSTACLE, points=points).scale.x = 0.3 * size
    hx, hy = georef.latlon_to_pixel(route.home.latitude, route.home.longitude)
    x0, y0 = min(0.0, hx), min(0.0, hy)   # home off the tile: the bridge's fence reaches it
    x1, y1 = max(float(georef.width_px), hx), max(float(georef.height_px), hy)
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
    add('fence', Marker.LINE_STRIP, _FENCE,
        points=[enu(x, y, height) for x, y in corners]).scale.x = 0.3 * size
    add('home', Marker.CUBE, _HOME)
    return MarkerArray(markers=markers)


def _circle(x: float, y: float, z: float, radius: float) -> list[Point]:
    return [Point(x=x + radius * math.cos(a), y=y + radius * math.sin(a), z=z)
            for a in (2.0 * math.pi * k / _CIRCLE_SEGMENTS for k in range(_CIRCLE_SEGMENTS + 1))]
