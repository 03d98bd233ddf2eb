"""An independent reader of a sortie's QGC WPL 110 file: what the vehicle will fly, measured
with pyproj's WGS-84 geodesics (not vlpa's own geo code), orbits counted (2 pi r x turns)."""
import math

from pyproj import Geod

_GEOD = Geod(ellps='WGS84')
TAKEOFF, WAYPOINT, LOITER_TURNS, RTL, LAND = 22, 16, 18, 20, 21


def read_flight(path):
    """(home (lat, lon), [(command, lat, lon, turns, radius)] of the items) of a file."""
    lines = open(path).read().splitlines()
    assert lines[0] == 'QGC WPL 110'
    rows = [line.split('\t') for line in lines[1:]]
    assert [int(r[0]) for r in rows] == list(range(len(rows)))
    home = (float(rows[0][8]), float(rows[0][9]))
    items = [(int(r[3]), float(r[8]), float(r[9]), float(r[4]), float(r[6])) for r in rows[1:]]
    return home, items


def flight_length_m(path) -> tuple[float, list[tuple[float, float]], list]:
    """(length from take-off to the return home, orbit centres, items) of a .waypoints file;
    asserts it is a complete flight: take-off at home first, ends with RTL or a landing at
    home."""
    home, items = read_flight(path)
    assert items[0][0] == TAKEOFF and (items[0][1], items[0][2]) == home
    last = items[-1]
    assert last[0] == RTL or (last[0] == LAND and math.dist(last[1:3], home) < 1e-7)
    points, orbits, centres = [home], 0.0, []
    for command, lat, lon, turns, radius in items[1:]:
        points.append(home if command == RTL else (lat, lon))
        if command == LOITER_TURNS:
            orbits += 2.0 * math.pi * radius * turns
            centres.append((lat, lon))
    if points[-1] != home:
        points.append(home)
    lats, lons = zip(*points)
    return _GEOD.line_length(lons, lats) + orbits, centres, items
