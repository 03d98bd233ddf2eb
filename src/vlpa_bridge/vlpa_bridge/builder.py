"""Turn a refined route into a MAVLink mission, and check missions against safety limits.

Limits are errors, never clamps: a mission that would break one is not built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .errors import BridgeCode, BridgeError
from .mission import (
    MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_LOITER_TO_ALT,
    MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_SPLINE_WAYPOINT,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_VTOL_LAND,
    MAV_CMD_NAV_VTOL_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_FRAME_MISSION,
    Geofence,
    Mission,
    MissionItem,
)

ALTITUDE_FRAMES = {'relative': MAV_FRAME_GLOBAL_RELATIVE_ALT, 'amsl': MAV_FRAME_GLOBAL}
FIRMWARES = ('ardupilot', 'px4')
_AMSL_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT)
# Heights above home, or above the terrain below the item: both must clear the ground.
_ABOVE_GROUND_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                        MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
_POSITION_FRAMES = _AMSL_FRAMES + _ABOVE_GROUND_FRAMES
# Items whose altitude is one the vehicle flies at (min..max above home) or lands at (0..max);
# any other item in a position frame (a region of interest, ...) is only bounded from above.
_FLIGHT_COMMANDS = frozenset((
    MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
    MAV_CMD_NAV_LOITER_TO_ALT, MAV_CMD_NAV_SPLINE_WAYPOINT, MAV_CMD_NAV_VTOL_TAKEOFF))
_LANDING_COMMANDS = frozenset((MAV_CMD_NAV_LAND, MAV_CMD_NAV_VTOL_LAND))
_KEEP_YAW = math.nan  # PX4 reads yaw 0 as "face north"; NaN keeps the current heading
# PX4's mission mode flies no NAV_LOITER_TURNS on multicopters (not among the commands of
# https://docs.px4.io/main/en/flight_modes_mc/mission.html#mission-commands; reported rejected or
# ignored, no SITL here to check): a PX4 orbit is flown as waypoints on the circle instead.
ORBIT_WAYPOINTS_PER_TURN = 12
_EARTH_RADIUS_M = 6371008.8


@dataclass(frozen=True)
class MissionOptions:
    """How a route becomes a mission.

    altitude_m and takeoff_altitude_m (None: altitude_m) are in altitude_frame, and the items
    carry them as given: 'relative' (MAV_FRAME_GLOBAL_RELATIVE_ALT, metres above home) or 'amsl'
    (MAV_FRAME_GLOBAL, metres above mean sea level). home_alt_amsl_m is NaN when unknown; AMSL
    altitudes need it. Every height above home must lie in [min_altitude_m, max_altitude_m].
    End of the mission: return_home -> the route must end at home (its planned return leg, never
    a straight line across obstacles), flown as waypoints, then NAV_LAND at home with land, else
    RTL (from above home, so harmless); land_at_last_target (only when the instruction asks) ->
    the route must end at its last target, NAV_LAND there (nothing checks the spot: a roof?);
    neither -> the mission ends at the last point. land needs one of the two.
    """

    altitude_m: float = 100.0
    altitude_frame: str = 'relative'
    home_alt_amsl_m: float = math.nan
    takeoff_altitude_m: float | None = None
    fly_around: bool = False
    orbit_radius_m: float = 20.0
    orbit_turns: float = 1.0
    return_home: bool = True
    land: bool = True
    land_at_last_target: bool = False
    firmware: str = 'ardupilot'
    min_altitude_m: float = 10.0
    max_altitude_m: float = 120.0
    max_items: int = 700


def _invalid(message: str) -> BridgeError:
    return BridgeError(BridgeCode.INVALID_INPUT, message)


def check_latlon(lat: float, lon: float, what: str) -> None:
    """Raise INVALID_INPUT unless (lat, lon) is a finite WGS-84 position."""
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise _invalid(f'{what}: coordinates must be finite, got ({lat}, {lon})')
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise _invalid(f'{what}: coordinates out of range, got ({lat}, {lon})')


def height_above_home(altitude: float, frame: int, home_alt_amsl_m: float,
                      what: str) -> float:
    """The height above home of `altitude` in MAVLink `frame`: the one place that converts
    altitude frames. AMSL needs a finite home altitude; raises INVALID_INPUT without one."""
    if frame not in _AMSL_FRAMES:
        return altitude
    if not math.isfinite(home_alt_amsl_m):
        raise _invalid(f'{what}: AMSL altitudes need the home altitude AMSL, which is unknown: '
                       "set the bridge parameter home_alt_amsl_m, give the route's home an "
                       'altitude, or give altitudes relative to home')
    return altitude - home_alt_amsl_m


def _check_limits(min_altitude_m: float, max_altitude_m: float) -> None:
    if not (math.isfinite(min_altitude_m) and math.isfinite(max_altitude_m)
            and 0.0 < min_altitude_m <= max_altitude_m):
        raise _invalid('altitude limits must satisfy 0 < min_altitude_m <= max_altitude_m, got '
                       f'{min_altitude_m} and {max_altitude_m}')


def _check_height(height: float, what: str, min_altitude_m: float, max_altitude_m: float,
                  lowest: float | None = None) -> None:
    """LIMIT_VIOLATION unless `height` above home lies in [lowest (default min), max]."""
    lowest = min_altitude_m if lowest is None else lowest
    if height < lowest:
        below = f'{-height:.1f} m below home' if height < 0 else f'{height:.1f} m above home'
        raise BridgeError(BridgeCode.LIMIT_VIOLATION,
                          f'{what}: {below} is under the minimum of {lowest} m above home')
    if height > max_altitude_m:
        raise BridgeError(BridgeCode.LIMIT_VIOLATION,
                          f'{what}: {height:.1f} m above home exceeds the limit of '
                          f'{max_altitude_m} m')


def _check_options(options: MissionOptions) -> None:
    if options.altitude_frame not in ALTITUDE_FRAMES:
        raise _invalid(f'altitude_frame must be one of {sorted(ALTITUDE_FRAMES)}, '
                       f'got {options.altitude_frame!r}')
    if options.firmware not in FIRMWARES:
        raise _invalid(f'firmware must be one of {FIRMWARES}, got {options.firmware!r}')
    if options.land and options.return_home == options.land_at_last_target:
        raise _invalid('land needs exactly one of return_home (land at home) and '
                       'land_at_last_target')
    if options.land_at_last_target and not options.land:
        raise _invalid('land_at_last_target without land')
    _check_limits(options.min_altitude_m, options.max_altitude_m)
    frame = ALTITUDE_FRAMES[options.altitude_frame]
    takeoff = options.altitude_m if options.takeoff_altitude_m is None else \
        options.takeoff_altitude_m
    for name, value in (('altitude_m', options.altitude_m), ('takeoff_altitude_m', takeoff)):
        if not math.isfinite(value):
            raise _invalid(f'{name} must be a finite number of metres, got {value}')
        height = height_above_home(value, frame, options.home_alt_amsl_m, name)
        _check_height(height, f'{name} {value} m {options.altitude_frame}',
                      options.min_altitude_m, options.max_altitude_m)
    if options.fly_around:
        for name, value in (('orbit_radius_m', options.orbit_radius_m),
                            ('orbit_turns', options.orbit_turns)):
            if not (math.isfinite(value) and value > 0.0):
                raise _invalid(f'{name} must be positive for fly-around, got {value}')
    if options.max_items < 1:
        raise _invalid(f'max_items must be at least 1, got {options.max_items}')


def _same_place(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return abs(a[0] - b[0]) < 1e-7 and abs(a[1] - b[1]) < 1e-7


def build_mission(home_latlon: tuple[float, float], route_latlon: Sequence[tuple[float, float]],
                  target_route_indices: Sequence[int], options: MissionOptions,
                  orbit_radii_m: Sequence[float] | None = None) -> Mission:
    """The mission flying `route_latlon` (home first and, when returning, last, optional).

    Take-off at home to the take-off altitude; every route vertex is a waypoint, except the
    vertices listed in `target_route_indices`, which become an orbit when `options.fly_around`
    (NAV_LOITER_TURNS; on PX4 waypoints on the circle, see orbit_waypoints) and a waypoint
    otherwise; then the ending described on MissionOptions. `orbit_radii_m`, one per target
    index, gives each orbit its own radius (0: that target is flown over); None: the options'.
    Raises BridgeError (INVALID_INPUT, LIMIT_VIOLATION) instead of building a bad mission.
    """
    _check_options(options)
    if orbit_radii_m is None:
        orbit_radii_m = [options.orbit_radius_m] * len(target_route_indices)
    if len(orbit_radii_m) != len(target_route_indices):
        raise _invalid(f'{len(orbit_radii_m)} orbit radii for {len(target_route_indices)} '
                       'targets')
    for radius in orbit_radii_m:
        if not (math.isfinite(radius) and 0.0 <= radius <= options.orbit_radius_m):
            raise _invalid(f'orbit radius {radius} m: must lie in 0..{options.orbit_radius_m} m '
                           '(the mission\'s orbit radius)')
    radius_at = dict(zip(target_route_indices, (float(r) for r in orbit_radii_m)))
    check_latlon(*home_latlon, what='home')
    if len(route_latlon) == 0:
        raise _invalid('empty route: nothing to fly')
    route = [(float(lat), float(lon)) for lat, lon in route_latlon]
    for i, (lat, lon) in enumerate(route):
        check_latlon(lat, lon, what=f'route point {i}')
    targets = set()
    for index in target_route_indices:
        if not 0 <= index < len(route):
            raise _invalid(f'target route index {index} is outside the route '
                           f'(0..{len(route) - 1})')
        if index in targets:
            raise _invalid(f'target route index {index} is listed twice')
        targets.add(index)
    if options.return_home and not _same_place(route[-1], home_latlon):
        raise _invalid(f'the mission returns home but the route ends at {route[-1]}, not at home '
                       f'{tuple(home_latlon)}: its return leg is missing (plan a closed route)')
    if options.land_at_last_target and max(targets, default=-1) != len(route) - 1:
        raise _invalid('land_at_last_target: the route does not end at its last target '
                       '(a closed route goes on to home)')

    frame = ALTITUDE_FRAMES[options.altitude_frame]
    alt = options.altitude_m
    takeoff_alt = alt if options.takeoff_altitude_m is None else options.takeoff_altitude_m
    ground = options.home_alt_amsl_m if frame == MAV_FRAME_GLOBAL else 0.0
    home = (float(home_latlon[0]), float(home_latlon[1]))

    items = [MissionItem(MAV_CMD_NAV_TAKEOFF, frame, home[0], home[1], takeoff_alt,
                         (0.0, 0.0, 0.0, _KEEP_YAW))]
    first = 1 if _same_place(route[0], home) and 0 not in targets else 0
    item_of_vertex = {}
    for i in range(first, len(route)):
        lat, lon = route[i]
        orbit = i in targets and options.fly_around and radius_at[i] > 0
        if orbit and options.firmware == 'px4':
            approach = route[i - 1] if i > 0 else home
            items.extend(MissionItem(MAV_CMD_NAV_WAYPOINT, frame, *point, alt,
                                     (0.0, 0.0, 0.0, _KEEP_YAW))
                         for point in orbit_waypoints((lat, lon), approach, radius_at[i],
                                                      options.orbit_turns))
        elif orbit:
            params = (float(options.orbit_turns), 0.0, radius_at[i], 0.0)
            items.append(MissionItem(MAV_CMD_NAV_LOITER_TURNS, frame, lat, lon, alt, params))
        else:
            items.append(MissionItem(MAV_CMD_NAV_WAYPOINT, frame, lat, lon, alt,
                                     (0.0, 0.0, 0.0, _KEEP_YAW)))
        item_of_vertex[i] = len(items) - 1
    if options.land:
        land_at = home if options.return_home else route[-1]
        items.append(MissionItem(MAV_CMD_NAV_LAND, frame, land_at[0], land_at[1], ground,
                                 (0.0, 0.0, 0.0, _KEEP_YAW)))
    elif options.return_home:
        items.append(MissionItem(MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_MISSION, 0.0, 0.0, 0.0))

    mission = Mission(home[0], home[1], float(options.home_alt_amsl_m), tuple(items),
                      target_items=tuple(item_of_vertex[i] for i in target_route_indices))
    validate_mission(mission, min_altitude_m=options.min_altitude_m,
                     max_altitude_m=options.max_altitude_m, max_items=options.max_items)
    return mission


def orbit_waypoints(centre: tuple[float, float], approach: tuple[float, float],
                    radius_m: float, turns: float) -> list[tuple[float, float]]:
    """`turns` clockwise turns of radius `radius_m` around `centre` as (lat, lon) waypoints,
    ORBIT_WAYPOINTS_PER_TURN per turn: entered and left on the side facing `approach`, the
    point the vehicle comes from (the centre itself when they coincide: entered from north)."""
    lat0, lon0 = math.radians(centre[0]), math.radians(centre[1])
    north = math.radians(approach[0]) - lat0
    east = (math.radians(approach[1]) - lon0) * math.cos(lat0)
    start = math.atan2(east, north) if (north, east) != (0.0, 0.0) else 0.0
    steps = max(1, math.ceil(turns * ORBIT_WAYPOINTS_PER_TURN - 1e-9))
    step = 2.0 * math.pi * turns / steps
    points = []
    for k in range(steps + 1):
        bearing = start + k * step   # clockwise seen from above: bearings grow
        d_north = radius_m * math.cos(bearing) / _EARTH_RADIUS_M
        d_east = radius_m * math.sin(bearing) / (_EARTH_RADIUS_M * math.cos(lat0))
        points.append((math.degrees(lat0 + d_north), math.degrees(lon0 + d_east)))
    return points


def validate_mission(mission: Mission, *, min_altitude_m: float = 10.0,
                     max_altitude_m: float = 120.0, max_items: int = 700) -> None:
    """Raise BridgeError unless `mission` is flyable within the limits.

    INVALID_MISSION: no items, a non-finite or out-of-range home or item position, a non-finite
    altitude, AMSL items with no home altitude (NaN). LIMIT_VIOLATION: more than `max_items`
    items, a height above home (relative items directly, AMSL items minus the home altitude,
    terrain-frame items above the terrain) over `max_altitude_m`, a flight item (waypoint,
    loiter, take-off, ...) under `min_altitude_m`, a landing below the ground (height < 0).
    """
    def bad(message: str) -> BridgeError:
        return BridgeError(BridgeCode.INVALID_MISSION, message)

    try:
        check_latlon(mission.home_lat, mission.home_lon, 'home')
        _check_limits(min_altitude_m, max_altitude_m)
    except BridgeError as exc:
        raise bad(exc.message) from exc
    if math.isinf(mission.home_alt_amsl):
        raise bad(f'home altitude must be finite or unknown (NaN), got {mission.home_alt_amsl}')
    if not mission.items:
        raise bad('the mission has no items')
    if len(mission.items) > max_items:
        raise BridgeError(BridgeCode.LIMIT_VIOLATION,
                          f'{len(mission.items)} items exceed the limit of {max_items}')
    for seq, item in enumerate(mission.items, start=1):
        if len(item.params) != 4:
            raise bad(f'item {seq}: params must hold param1..param4')
        if not (math.isfinite(item.lat) and math.isfinite(item.lon)):
            raise bad(f'item {seq}: coordinates must be finite, got ({item.lat}, {item.lon})')
        if item.frame not in _POSITION_FRAMES:
            continue
        try:
            check_latlon(item.lat, item.lon, f'item {seq}')
            if not math.isfinite(item.alt):
                raise _invalid(f'item {seq}: altitude must be finite, got {item.alt}')
            height = height_above_home(item.alt, item.frame, mission.home_alt_amsl,
                                       f'item {seq}')
        except BridgeError as exc:
            raise bad(exc.message) from exc
        what = f'item {seq} (command {item.command}, frame {item.frame})'
        if item.command in _FLIGHT_COMMANDS:
            _check_height(height, what, min_altitude_m, max_altitude_m)
        else:
            lowest = 0.0 if item.command in _LANDING_COMMANDS else -math.inf
            _check_height(height, what, min_altitude_m, max_altitude_m, lowest)


def geofence_from_bounds(nw_lat: float, nw_lon: float, se_lat: float, se_lon: float,
                         margin_m: float = 0.0) -> Geofence:
    """An inclusion fence on these bounds (the tile's, home's included), `margin_m` outside
    them: NW, NE, SE, SW."""
    check_latlon(nw_lat, nw_lon, 'fence north-west corner')
    check_latlon(se_lat, se_lon, 'fence south-east corner')
    if not (nw_lat > se_lat and se_lon > nw_lon):
        raise _invalid('fence bounds must have north > south and east > west, got '
                       f'NW ({nw_lat}, {nw_lon}) SE ({se_lat}, {se_lon})')
    if not (math.isfinite(margin_m) and margin_m >= 0.0):
        raise _invalid(f'fence margin must be >= 0 m, got {margin_m}')
    d_lat = math.degrees(margin_m / _EARTH_RADIUS_M)
    d_lon = d_lat / math.cos(math.radians((nw_lat + se_lat) / 2.0))
    north, south, west, east = nw_lat + d_lat, se_lat - d_lat, nw_lon - d_lon, se_lon + d_lon
    corners = ((north, west), (north, east), (south, east), (south, west))
    return Geofence(tuple((float(a), float(b)) for a, b in corners), inclusion=True)


def check_inside_fence(mission: Mission, fence: Geofence) -> None:
    """LIMIT_VIOLATION naming the first item (a loiter: its circle) outside the inclusion fence
    from geofence_from_bounds: a vehicle would take its fence action (RTL, land) there."""
    lats = [lat for lat, _ in fence.polygon]
    lons = [lon for _, lon in fence.polygon]
    for seq, item in enumerate(mission.items, start=1):
        if item.frame not in _POSITION_FRAMES:
            continue
        radius = abs(item.params[2]) if item.command == MAV_CMD_NAV_LOITER_TURNS else 0.0
        d_lat = math.degrees(radius / _EARTH_RADIUS_M)
        d_lon = d_lat / math.cos(math.radians(item.lat))
        if not (min(lats) <= item.lat - d_lat and item.lat + d_lat <= max(lats)
                and min(lons) <= item.lon - d_lon and item.lon + d_lon <= max(lons)):
            raise BridgeError(BridgeCode.LIMIT_VIOLATION,
                              f'item {seq} ({item.lat:.7f}, {item.lon:.7f}'
                              f'{f", radius {radius:g} m" if radius else ""}) is outside the '
                              'geofence: widen fence_margin_m or keep targets off the edge')
