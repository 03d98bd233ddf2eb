"""vlpa_interfaces messages <-> the plain planning types (no rclpy: message classes only).

Shared by every node of the graph, so the tile, home and `map` frame mean the same everywhere.
"""
import math
from dataclasses import dataclass

import numpy as np

from geometry_msgs.msg import Point32, Polygon, PoseStamped
from nav_msgs.msg import Path
from vlpa_interfaces.msg import (ErrorCode, GeoReference as GeoReferenceMsg, MissionOptions,
                                 PlanningGrid, PointedObject, Route)

from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.geo import (AffineGeoReference, AnyGeoReference, GeoReference, LocalFrame,
                               path_length_m)
from vlpa_planning.grid import ObstacleGrid
from vlpa_planning.sorties import orbit_length

MAP_FRAME = 'map'
# A grid extended to reach a home off the image holds at most this many cells (16 MB, and about
# 10x that in search arrays): 30 km of ground at 7.5 m cells
REACH_MAX_CELLS = 16_000_000


def georef_from_msg(msg: GeoReferenceMsg) -> AnyGeoReference:
    """The corners, or with a `crs` the affine map (GeoReference.msg). Raises
    PlanningError(INVALID_INPUT) on a degenerate reference or an unknown CRS."""
    if msg.crs:
        return AffineGeoReference(msg.crs, tuple(msg.transform), int(msg.width_px),
                                  int(msg.height_px))
    return GeoReference(msg.nw_lat, msg.nw_lon, msg.se_lat, msg.se_lon,
                        int(msg.width_px), int(msg.height_px))


def georef_to_msg(georef: AnyGeoReference) -> GeoReferenceMsg:
    """An affine reference keeps its CRS and transform; its corners are its bounding box."""
    if isinstance(georef, AffineGeoReference):
        north, west, south, east = georef.bounds_latlon()
        return GeoReferenceMsg(nw_lat=north, nw_lon=west, se_lat=south, se_lon=east,
                               width_px=georef.width_px, height_px=georef.height_px,
                               crs=georef.crs, transform=list(georef.transform))
    return GeoReferenceMsg(nw_lat=georef.nw_lat, nw_lon=georef.nw_lon, se_lat=georef.se_lat,
                           se_lon=georef.se_lon, width_px=georef.width_px,
                           height_px=georef.height_px)


def returns_home(options: MissionOptions) -> bool:
    """Whether the mission ends at home: asked to return, or to land (at home) anywhere but at
    the last target (MissionOptions.msg)."""
    return options.return_home or (options.land and not options.land_at_last_target)


def flight_limit(options: MissionOptions) -> float:
    """options.max_flight_m, 0 when there is none; PlanningError(INVALID_INPUT) when it is
    negative or not finite, or asks for sorties (closed flights) of a mission that lands at its
    last target."""
    limit = float(options.max_flight_m)
    if not (math.isfinite(limit) and limit >= 0.0):
        raise PlanningError(PlanningCode.INVALID_INPUT, f'max_flight_m {limit} must be a finite '
                            'length >= 0 (0: no limit)')
    if limit > 0.0 and options.land_at_last_target:
        raise PlanningError(PlanningCode.INVALID_INPUT, 'a flight limit splits the targets into '
                            'flights that return home, so none lands at the last target: '
                            'drop one of the two')
    return limit


# The default smallest orbit radius, m: a multicopter's; fixed wings need their loiter radius.
MIN_ORBIT_RADIUS_M = 10.0


def orbit_radii(route) -> list[float]:
    """The orbit radius of each visited target (entry k for route.order[k]): the route's own
    orbit_radii_m where the astar node fitted them, else the options' radius; 0 where a target
    is flown over, and everywhere without fly_around."""
    options = route.options
    if not options.fly_around or options.orbit_radius_m <= 0:
        return [0.0] * len(route.order)
    if len(route.orbit_radii_m) == len(route.order):
        return [float(r) for r in route.orbit_radii_m]
    return [float(options.orbit_radius_m)] * len(route.order)


def visit_length(options: MissionOptions) -> float:
    """What flying at one target adds to a flight: its orbit when fly_around (as the bridge
    flies it: orbit_turns, 0 meaning 1), else nothing."""
    if not options.fly_around or options.orbit_radius_m <= 0:
        return 0.0
    return orbit_length(options.orbit_radius_m, options.orbit_turns or 1.0)


def sortie_ranges(route) -> list[tuple[int, int]]:
    """Each sortie's targets as a [first, end) range of route.order (sortie_starts; none
    given: one flight)."""
    starts = list(route.sortie_starts) or [0]
    return list(zip(starts, starts[1:] + [len(route.order)]))


def sortie_path(route, k: int) -> tuple[list, list[int]]:
    """Sortie k's poses (take-off at home to its end) and its targets' indices among them."""
    pose_starts = list(route.sortie_pose_starts) or [0]
    first, end = sortie_ranges(route)[k]
    begin = pose_starts[k]
    stop = pose_starts[k + 1] + 1 if k + 1 < len(pose_starts) else len(route.path.poses)
    return (list(route.path.poses[begin:stop]),
            [i - begin for i in route.target_pose_index[first:end]])


def default_home_pixel(georef: AnyGeoReference) -> tuple[float, float]:
    """The papers' take-off point: (10 %, 10 %) of the tile."""
    return 0.1 * georef.width_px, 0.1 * georef.height_px


def move_targets(targets, indices, planned_px, georef: AnyGeoReference) -> None:
    """Puts targets[i] (PointedObject) at its planned tile pixel point, its lat/lon with it,
    for each i of `indices` whose point the planner moved (out of an obstacle)."""
    for i, (x, y) in zip(indices, planned_px):
        target = targets[i]
        if (target.x, target.y) != (x, y):
            target.x, target.y = float(x), float(y)
            target.latitude, target.longitude = georef.pixel_to_latlon(x, y)


def pointed_object(label: str, x: float, y: float, georef: AnyGeoReference | None,
                   score: float = 1.0, region=None) -> PointedObject:
    """A PointedObject; lat/lon from the tile when `georef` is given, else 0.

    `region` is an iterable of (x, y) pixel vertices, or None.
    """
    lat, lon = georef.pixel_to_latlon(x, y) if georef is not None else (0.0, 0.0)
    polygon = Polygon(points=[Point32(x=float(px), y=float(py), z=0.0)
                              for px, py in (region if region is not None else ())])
    return PointedObject(label=label, x=float(x), y=float(y), latitude=lat, longitude=lon,
                         score=float(score), region=polygon)


def region_of(obj: PointedObject) -> list[tuple[float, float]]:
    return [(p.x, p.y) for p in obj.region.points]


def path_from_pixels(points_px, georef: AnyGeoReference, home_latlon: tuple[float, float],
                     altitude_m: float, stamp) -> Path:
    """Pixel polyline -> nav_msgs/Path in `map` (ENU metres, origin at home)."""
    frame = LocalFrame(*home_latlon)
    path = Path()
    path.header.frame_id = MAP_FRAME
    path.header.stamp = stamp
    for x, y in points_px:
        east, north = frame.to_enu(*georef.pixel_to_latlon(x, y))
        pose = PoseStamped()
        pose.header = path.header
        pose.pose.position.x = east
        pose.pose.position.y = north
        pose.pose.position.z = float(altitude_m)
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    return path


def path_to_latlon(path: Path, home_latlon: tuple[float, float]) -> list[tuple[float, float]]:
    frame = LocalFrame(*home_latlon)
    return [frame.to_latlon(p.pose.position.x, p.pose.position.y) for p in path.poses]


def path_to_pixels(path: Path, georef: AnyGeoReference,
                   home_latlon: tuple[float, float]) -> list[tuple[float, float]]:
    return [georef.latlon_to_pixel(lat, lon) for lat, lon in path_to_latlon(path, home_latlon)]


def error(code: int = ErrorCode.SUCCESS, message: str = '') -> ErrorCode:
    """An ErrorCode message whose `name` is the constant's name."""
    names = {getattr(ErrorCode, n): n for n in dir(ErrorCode)
             if n.isupper() and isinstance(getattr(ErrorCode, n), int)}
    return ErrorCode(code=int(code), name=names.get(int(code), 'UNKNOWN'), message=message)


def obstacle_grid(msg, cell_px: float, margin_m: float, obstacle_radius_px: float):
    """The ObstacleGrid of a Scene or Route: regions as polygons, bare points as discs."""
    georef = georef_from_msg(msg.georef)
    polygons, discs = [], []
    for obstacle in msg.obstacles:
        region = region_of(obstacle)
        if len(region) >= 3:
            polygons.append(region)
        else:
            discs.append((obstacle.x, obstacle.y, obstacle_radius_px))
    return ObstacleGrid.from_obstacles(
        georef.width_px, georef.height_px, cell_px=cell_px, discs=discs, polygons=polygons,
        margin_m=margin_m, metres_per_px=georef.metres_per_pixel())


@dataclass(frozen=True)
class PlanningFrame:
    """The grid the planners work on and how its pixels relate to the tile's: a tile point
    (x, y) is (x + dx, y + dy) on the grid. `note` says when the grid reaches past the image."""

    grid: ObstacleGrid
    dx: float = 0.0
    dy: float = 0.0
    note: str = ''

    def on_grid(self, points) -> list[tuple[float, float]]:
        return [(float(x) + self.dx, float(y) + self.dy) for x, y in points]

    def on_tile(self, points) -> list[tuple[float, float]]:
        return [(float(x) - self.dx, float(y) - self.dy) for x, y in points]


def planning_frame(grid: ObstacleGrid, places: dict) -> PlanningFrame:
    """The tile's grid, extended to every named place off the image ({'home': (x, y)} in tile
    pixels): the ground around the tile is free there, as the image does not show it, and the
    note names each place and how far off it is. OUTSIDE_MAP past REACH_MAX_CELLS."""
    off = {name: p for name, p in places.items()   # not finite: the planner's INVALID_INPUT
           if all(math.isfinite(v) for v in p) and not grid.in_map(*p)}
    if not off:
        return PlanningFrame(grid)
    far = []
    for name, (x, y) in off.items():
        edge = (min(max(x, 0.0), grid.width_px), min(max(y, 0.0), grid.height_px))
        far.append(f'{name} is {grid.ground_distance((x, y), edge):.0f} m off the image')
    try:
        wide, (dx, dy) = grid.reaching(list(off.values()), max_cells=REACH_MAX_CELLS)
    except PlanningError as exc:
        raise PlanningError(PlanningCode.OUTSIDE_MAP, f'{"; ".join(far)}: {exc.message}') \
            from exc
    return PlanningFrame(wide, dx, dy, f'{"; ".join(far)}: the planning grid is extended to '
                         'it, and the legs there are planned over ground the image does not '
                         'show, as free')


def grid_to_msg(frame: PlanningFrame, safety_margin_m: float,
                obstacle_radius_px: float) -> PlanningGrid:
    """The frame's grid as a message, with the parameters it was built with."""
    grid = frame.grid
    return PlanningGrid(cell_px=grid.cell_px, safety_margin_m=float(safety_margin_m),
                        obstacle_radius_px=float(obstacle_radius_px), width_px=grid.width_px,
                        height_px=grid.height_px, offset_x_px=frame.dx, offset_y_px=frame.dy,
                        rows=grid.n_rows, cols=grid.n_cols,
                        occupied=np.packbits(grid.occupied, axis=None).tobytes())


def frame_from_msg(msg: PlanningGrid, metres_per_px) -> PlanningFrame:
    """The PlanningFrame a PlanningGrid carries (metres_per_px: its georef's); INVALID_INPUT
    when its cells do not fit its sizes."""
    cells = int(msg.rows) * int(msg.cols)
    packed = np.frombuffer(bytes(msg.occupied), np.uint8)
    if cells == 0 or packed.size != (cells + 7) // 8:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'planning grid of {msg.rows} x '
                            f'{msg.cols} cells carries {packed.size} bytes')
    occupied = np.unpackbits(packed, count=cells).reshape(msg.rows, msg.cols).astype(bool)
    grid = ObstacleGrid(occupied, float(msg.cell_px), int(msg.width_px), int(msg.height_px),
                        tuple(float(v) for v in metres_per_px))
    return PlanningFrame(grid, float(msg.offset_x_px), float(msg.offset_y_px))


def pixel_path_length_m(points_px, georef: AnyGeoReference) -> float:
    """True WGS-84 length of a pixel polyline."""
    return path_length_m([georef.pixel_to_latlon(x, y) for x, y in points_px])


def fill_route_geometry(route, legs_px, georef: AnyGeoReference,
                        sortie_starts=(0,)) -> None:
    """Set route.path, target_pose_index, leg_lengths_m, length_m and the sortie fields from
    pixel legs (route.order, route.closed and, when fitted, route.orbit_radii_m set).

    Sortie k holds the targets from sortie_starts[k] of route.order on; `legs_px` are its legs
    after the previous sortie's: home -> its first target, ..., its last -> home when closed.
    Consecutive legs share their end points, which appear once in the path.
    """
    home = (route.home.latitude, route.home.longitude)
    route.sortie_starts = [int(s) for s in sortie_starts]
    legs = iter(legs_px)
    turns = route.options.orbit_turns or 1.0
    visits = [orbit_length(r, turns) if r > 0 else 0.0 for r in orbit_radii(route)]
    points, target_index, lengths, pose_starts, sortie_lengths = [], [], [], [], []
    for first, end in sortie_ranges(route):
        pose_starts.append(max(len(points) - 1, 0))
        flown = 0.0
        for k in range(end - first + route.closed):
            leg = [tuple(p) for p in next(legs)]
            points.extend(leg if not points else leg[1:])
            if k < end - first:
                target_index.append(len(points) - 1)
            lengths.append(pixel_path_length_m(leg, georef))
            flown += lengths[-1]
        sortie_lengths.append(flown + sum(visits[first:end]))
    route.path = path_from_pixels(points, georef, home, route.options.altitude_m,
                                  route.header.stamp)
    route.target_pose_index = target_index
    route.leg_lengths_m = lengths
    route.length_m = float(sum(lengths))
    route.sortie_pose_starts = pose_starts
    route.sortie_lengths_m = sortie_lengths


def route_from(msg, error_code: ErrorCode, stamp):
    """A Route carrying a Scene's or Route's mission, tile, home, targets and options."""
    route = Route(mission_id=msg.mission_id, georef=msg.georef, home=msg.home,
                  targets=list(msg.targets), obstacles=list(msg.obstacles),
                  options=msg.options, output_dir=msg.output_dir,
                  warnings=list(msg.warnings), error=error_code)
    route.header.frame_id = MAP_FRAME
    route.header.stamp = stamp
    return route
