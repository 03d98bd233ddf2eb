"""Mission items as MISSION_ITEM_INT carries them, and the readback comparison.

Pure data (no I/O): lat/lon as degrees x 1e7 integers, params and altitude as float32 on the
wire. Two conventions: 'ardupilot' sends home as seq 0 and the mission items from seq 1; 'px4'
sends the items from seq 0.

ArduPilot keeps less than the wire carries (AP_Mission's mavlink_int_to_mission_cmd and
mission_cmd_to_mavlink_int, https://github.com/ArduPilot/ardupilot/blob/master/libraries/
AP_Mission/AP_Mission.cpp; https://ardupilot.org/copter/docs/mission-command-list.html):
altitudes in whole centimetres; no param2-4 of NAV_WAYPOINT, NAV_TAKEOFF and NAV_LAND on Copter
(yaw is not supported there; they read back 0); LOITER_TURNS' turns and radius packed as whole
numbers into one 16-bit field (radius <= 255 m); frames read back with or without the _INT
suffix. So under that convention the items go out as ArduPilot stores them (whole turns and
metres, 0 for unsupported params), and the readback is compared within what it keeps.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple, Sequence

from .errors import BridgeCode, BridgeError
from .mission import (MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_TAKEOFF,
                      MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT,
                      MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                      MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
                      FenceCircle, Geofence, Mission, MissionItem, RallyPoint)

CONVENTIONS = ('ardupilot', 'px4')
_FENCE_INCLUSION = 5001   # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_FENCE_EXCLUSION = 5002   # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_FENCE_CIRCLE_INCLUSION = 5003   # MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
_FENCE_CIRCLE_EXCLUSION = 5004   # MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
_RALLY_POINT = 5100   # MAV_CMD_NAV_RALLY_POINT
_RALLY_ALT_RESOLUTION_M = 1.0   # ArduPilot keeps a rally point's altitude in whole metres
_ARDUPILOT_NO_P2_P4 = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND)
_ARDUPILOT_MAX_LOITER_RADIUS_M = 255
_ARDUPILOT_ALT_RESOLUTION_M = 0.01
_SAME_FRAME = {MAV_FRAME_GLOBAL_INT: MAV_FRAME_GLOBAL,
               MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT,
               MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: MAV_FRAME_GLOBAL_TERRAIN_ALT}


class WireItem(NamedTuple):
    """A mission item as MISSION_ITEM_INT carries it."""

    seq: int
    frame: int
    command: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


def _to_int7(degrees: float) -> int:
    return int(round(degrees * 1e7))


def to_wire(mission: Mission, convention: str = 'ardupilot') -> list[WireItem]:
    """The MISSION_ITEM_INT sequence for `mission` under `convention` (home at seq 0 or not)."""
    if convention not in CONVENTIONS:
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'convention must be one of {CONVENTIONS}, got {convention!r}')
    items: list[MissionItem] = list(mission.items)
    if convention == 'ardupilot':
        # The vehicle replaces seq 0 with its own home, so an unknown home altitude goes as 0.
        home_alt = mission.home_alt_amsl if math.isfinite(mission.home_alt_amsl) else 0.0
        items.insert(0, MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, mission.home_lat,
                                    mission.home_lon, home_alt))
    wire = [WireItem(seq, int(item.frame), int(item.command), 1 if item.autocontinue else 0,
                     *(float(p) for p in item.params), _to_int7(item.lat), _to_int7(item.lon),
                     float(item.alt))
            for seq, item in enumerate(items)]
    return [_as_ardupilot_stores(item) for item in wire] if convention == 'ardupilot' else wire


def fence_to_wire(fences: Sequence[Geofence | FenceCircle]) -> list[WireItem]:
    """The MAV_MISSION_TYPE_FENCE items of `fences`: each polygon vertex a
    NAV_FENCE_POLYGON_VERTEX_INCLUSION (or _EXCLUSION) with the polygon's vertex count in
    param1, each circle a NAV_FENCE_CIRCLE_INCLUSION (or _EXCLUSION) with its radius in param1
    (https://mavlink.io/en/services/geofence.html)."""
    wire: list[WireItem] = []
    for fence in fences:
        if isinstance(fence, FenceCircle):
            if not (math.isfinite(fence.radius_m) and fence.radius_m > 0):
                raise BridgeError(BridgeCode.INVALID_MISSION,
                                  f'a fence circle needs a positive radius, got {fence.radius_m}')
            command = _FENCE_CIRCLE_INCLUSION if fence.inclusion else _FENCE_CIRCLE_EXCLUSION
            wire.append(WireItem(len(wire), MAV_FRAME_GLOBAL, command, 1, float(fence.radius_m),
                                 0.0, 0.0, 0.0, _to_int7(fence.lat), _to_int7(fence.lon), 0.0))
            continue
        if len(fence.polygon) < 3:
            raise BridgeError(BridgeCode.INVALID_MISSION,
                              f'a fence polygon needs 3 vertices, got {len(fence.polygon)}')
        command = _FENCE_INCLUSION if fence.inclusion else _FENCE_EXCLUSION
        for lat, lon in fence.polygon:
            wire.append(WireItem(len(wire), MAV_FRAME_GLOBAL, command, 1,
                                 float(len(fence.polygon)), 0.0, 0.0, 0.0, _to_int7(lat),
                                 _to_int7(lon), 0.0))
    return wire


def rally_to_wire(points: Sequence[RallyPoint]) -> list[WireItem]:
    """The MAV_MISSION_TYPE_RALLY items of `points`: NAV_RALLY_POINT, altitude above home
    (https://mavlink.io/en/services/mission.html#rally-points)."""
    return [WireItem(seq, MAV_FRAME_GLOBAL_RELATIVE_ALT, _RALLY_POINT, 1, 0.0, 0.0, 0.0, 0.0,
                     _to_int7(point.lat), _to_int7(point.lon), float(point.alt))
            for seq, point in enumerate(points)]


def compare_points(sent: list[WireItem], got: list[WireItem]) -> str | None:
    """None when the vehicle holds the fence (or rally) items sent: command, position and
    param1 (vertex count, circle radius) exact, a rally point's altitude within a metre; what
    else such an item carries is not used, and autopilots differ in it."""
    if len(sent) != len(got):
        return f'vehicle holds {len(got)} items, {len(sent)} were sent'
    for a, b in zip(sent, got):
        for name in ('seq', 'command', 'x', 'y'):
            if getattr(a, name) != getattr(b, name):
                return f'item {a.seq}: {name} sent {getattr(a, name)}, read {getattr(b, name)}'
        if round(b.param1) != a.param1:
            return f'item {a.seq}: param1 sent {a.param1:g}, read {b.param1:g}'
        if a.command == _RALLY_POINT and abs(a.z - b.z) >= _RALLY_ALT_RESOLUTION_M:
            return f'item {a.seq}: altitude sent {a.z:g}, read {b.z:g}'
    return None


def _as_ardupilot_stores(item: WireItem) -> WireItem:
    if item.command in _ARDUPILOT_NO_P2_P4:
        return item._replace(param2=0.0, param3=0.0, param4=0.0)
    if item.command == MAV_CMD_NAV_LOITER_TURNS:
        turns, radius = round(item.param1), round(item.param3)
        if not 1 <= turns <= 255 or abs(radius) > _ARDUPILOT_MAX_LOITER_RADIUS_M:
            raise BridgeError(BridgeCode.INVALID_MISSION,
                              f'item {item.seq}: ArduPilot stores LOITER_TURNS with 1-255 whole '
                              f'turns and a radius up to {_ARDUPILOT_MAX_LOITER_RADIUS_M} m, '
                              f'got {item.param1:g} turns of {item.param3:g} m')
        return item._replace(param1=float(turns), param3=float(radius))
    return item


def _float32(value: float) -> float:
    return struct.unpack('<f', struct.pack('<f', value))[0]


def _same_float(sent: float, got: float) -> bool:
    if math.isnan(sent) or math.isnan(got):
        return math.isnan(sent) and math.isnan(got)
    return math.isclose(_float32(sent), got, rel_tol=1e-6, abs_tol=1e-6)


def compare_wire(sent: list[WireItem], got: list[WireItem], convention: str) -> str | None:
    """None when `got` equals `sent`, else the first difference in words.

    Integers (frame, command, autocontinue, x, y) must match exactly, floats as float32.
    ArduPilot overwrites seq 0 with its own home, so under that convention only its presence
    is checked, and the rest within what ArduPilot keeps (see the module's docstring).
    """
    if len(sent) != len(got):
        return f'vehicle holds {len(got)} items, {len(sent)} were sent'
    ardupilot = convention == 'ardupilot'
    for a, b in zip(sent[ardupilot:], got[ardupilot:]):
        for name in ('seq', 'command', 'autocontinue', 'x', 'y'):
            if getattr(a, name) != getattr(b, name):
                return f'item {a.seq}: {name} sent {getattr(a, name)}, read {getattr(b, name)}'
        frames = (a.frame, b.frame) if not ardupilot else \
            (_SAME_FRAME.get(a.frame, a.frame), _SAME_FRAME.get(b.frame, b.frame))
        if frames[0] != frames[1]:
            return f'item {a.seq}: frame sent {a.frame}, read {b.frame}'
        params = ('param1',) if ardupilot and a.command in _ARDUPILOT_NO_P2_P4 else \
            ('param1', 'param2', 'param3', 'param4')
        for name in params:
            if not _same_float(getattr(a, name), getattr(b, name)):
                return f'item {a.seq}: {name} sent {getattr(a, name)}, read {getattr(b, name)}'
        same_z = abs(a.z - b.z) <= _ARDUPILOT_ALT_RESOLUTION_M / 2 + 1e-4 if ardupilot else \
            _same_float(a.z, b.z)
        if not same_z:
            return f'item {a.seq}: z sent {a.z}, read {b.z}'
    return None
