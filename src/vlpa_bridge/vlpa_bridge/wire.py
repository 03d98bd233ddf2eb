"""Mission items as MISSION_ITEM_INT carries them, and the readback comparison.

Pure data (no I/O): lat/lon as degrees x 1e7 integers, params and altitude as float32 on the
wire. Two conventions: 'ardupilot' sends home as seq 0 and the mission items from seq 1; 'px4'
sends the items from seq 0.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from .errors import BridgeCode, BridgeError
from .mission import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, Mission, MissionItem

CONVENTIONS = ('ardupilot', 'px4')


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
    return [WireItem(seq, int(item.frame), int(item.command), 1 if item.autocontinue else 0,
                     *(float(p) for p in item.params), _to_int7(item.lat), _to_int7(item.lon),
                     float(item.alt))
            for seq, item in enumerate(items)]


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
    is checked.
    """
    if len(sent) != len(got):
        return f'vehicle holds {len(got)} items, {len(sent)} were sent'
    first = 1 if convention == 'ardupilot' else 0
    for a, b in zip(sent[first:], got[first:]):
        for name in ('seq', 'frame', 'command', 'autocontinue', 'x', 'y'):
            if getattr(a, name) != getattr(b, name):
                return f'item {a.seq}: {name} sent {getattr(a, name)}, read {getattr(b, name)}'
        for name in ('param1', 'param2', 'param3', 'param4', 'z'):
            if not _same_float(getattr(a, name), getattr(b, name)):
                return f'item {a.seq}: {name} sent {getattr(a, name)}, read {getattr(b, name)}'
    return None
