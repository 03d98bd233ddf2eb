"""Plain mission data: what the vehicle flies, independent of files and links.

Coordinates are WGS-84 degrees, altitudes metres in the item's MAVLink frame. Home is kept apart
from the flight items; the ArduPilot convention of sending home as seq 0 is applied by the link.
"""

from __future__ import annotations

from dataclasses import dataclass

MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LOITER_TURNS = 18
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT = 30
MAV_CMD_NAV_LOITER_TO_ALT = 31
MAV_CMD_NAV_SPLINE_WAYPOINT = 82
MAV_CMD_NAV_VTOL_TAKEOFF = 84
MAV_CMD_NAV_VTOL_LAND = 85


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item (MISSION_ITEM_INT semantics, lat/lon in degrees here)."""

    command: int
    frame: int
    lat: float
    lon: float
    alt: float
    params: tuple = (0.0, 0.0, 0.0, 0.0)
    autocontinue: bool = True


@dataclass(frozen=True)
class Geofence:
    """One fence polygon as (lat, lon) vertices; inclusion keeps the vehicle inside it."""

    polygon: tuple[tuple[float, float], ...]
    inclusion: bool = True


@dataclass(frozen=True)
class FenceCircle:
    """A circular fence around (lat, lon), radius in metres; an exclusion keeps the vehicle out."""

    lat: float
    lon: float
    radius_m: float
    inclusion: bool = False


@dataclass(frozen=True)
class RallyPoint:
    """A place RTL may fly to (and land at) instead of home; alt metres above home."""

    lat: float
    lon: float
    alt: float


@dataclass(frozen=True)
class Mission:
    """Home (altitude AMSL, NaN when unknown) and the flight items; home is NOT among the
    items. `fence`: the geofence uploaded with it (MAV_MISSION_TYPE_FENCE): polygons
(Geofence) and circles (FenceCircle), inclusions and exclusions, none when empty. `rally`: its
rally points (MAV_MISSION_TYPE_RALLY), none when empty.
    `target_items`: for each target flown, in visiting order, the index in `items` of the item
    that completes it (its orbit, the last waypoint on its circle, or its waypoint); empty for a
    mission read from a file, which names no targets. `target_ids`: each of those targets'
    index in its route's target list, when the mission was built from a route."""

    home_lat: float
    home_lon: float
    home_alt_amsl: float
    items: tuple[MissionItem, ...]
    fence: tuple[Geofence | FenceCircle, ...] = ()
    rally: tuple[RallyPoint, ...] = ()
    target_items: tuple[int, ...] = ()
    target_ids: tuple[int, ...] = ()
