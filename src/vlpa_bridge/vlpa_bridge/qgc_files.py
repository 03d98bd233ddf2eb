"""QGroundControl mission files: the JSON `.plan` (file version 1, mission version 2) and the
plain-text `QGC WPL 110` `.waypoints` format, with readers for both.

Writes are atomic: the text goes to a temporary file in the target folder, is flushed to disk and
then renamed over the target, so a crash leaves either the old file or the new one.
Every malformed input raises BridgeError(FILE_ERROR) naming the file and, where known, the line.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from .errors import BridgeCode, BridgeError
from .mission import (
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_MISSION,
    MAV_CMD_NAV_WAYPOINT,
    FenceCircle,
    Geofence,
    Mission,
    MissionItem,
    RallyPoint,
)

WPL_HEADER = 'QGC WPL 110'

FIRMWARE_TYPES = {'ardupilot': 3, 'px4': 12}  # MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4
MAV_TYPE_QUADROTOR = 2

# QGroundControl's AltMode enum: 1 relative to home, 2 AMSL, 4 terrain frame.
_ALTITUDE_MODE_BY_FRAME = {
    MAV_FRAME_GLOBAL_RELATIVE_ALT: 1,
    MAV_FRAME_GLOBAL: 2,
    MAV_FRAME_GLOBAL_TERRAIN_ALT: 4,
}


def _file_error(path, message: str) -> BridgeError:
    return BridgeError(BridgeCode.FILE_ERROR, f'{path}: {message}')


def atomic_write(path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file, fsync and rename: a crash leaves the old
    file or the new one, never half of one. A new file gets mode 0644, an existing one keeps its
    mode. Raises BridgeError(FILE_ERROR)."""
    target = Path(path)
    try:
        mode = target.stat().st_mode & 0o777 if target.exists() else 0o644
        fd, tmp_name = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                                        dir=target.parent)
    except OSError as exc:
        raise _file_error(path, f'cannot create a temporary file: {exc}') from exc
    try:
        with os.fdopen(fd, 'wb') as handle:
            handle.write(data)
            handle.flush()
            os.fchmod(handle.fileno(), mode)
            os.fsync(handle.fileno())
        os.replace(tmp_name, target)
    except OSError as exc:
        try:
            os.unlink(tmp_name)
        except OSError:
            pass
        raise _file_error(path, f'cannot write: {exc}') from exc


def _read_text(path) -> str:
    try:
        with open(path, 'r', encoding='utf-8', newline=None) as handle:
            return handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise _file_error(path, f'cannot read: {exc}') from exc


# ---------------------------------------------------------------------------------------------
# QGC WPL 110 (.waypoints)


def _wpl_float(value: float, decimals: int) -> str:
    return f'{value:.{decimals}f}' if math.isfinite(value) else repr(float(value))


def _wpl_row(index: int, current: int, item: MissionItem) -> str:
    fields = [str(index), str(current), str(item.frame), str(item.command)]
    fields += [_wpl_float(float(p), 8) for p in item.params]
    fields += [_wpl_float(item.lat, 8), _wpl_float(item.lon, 8), _wpl_float(item.alt, 6)]
    fields.append('1' if item.autocontinue else '0')
    return '\t'.join(fields)


def waypoints_text(mission: Mission) -> str:
    """The QGC WPL 110 text of `mission`: home (AMSL, frame 0) on row 0, then the items."""
    home = MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, mission.home_lat,
                       mission.home_lon, mission.home_alt_amsl)
    rows = [WPL_HEADER, _wpl_row(0, 1, home)]
    rows += [_wpl_row(i, 0, item) for i, item in enumerate(mission.items, start=1)]
    return '\n'.join(rows) + '\n'


def write_waypoints(path, mission: Mission) -> None:
    """Write `mission` as a QGC WPL 110 file (tab-separated, home on row 0), atomically."""
    atomic_write(path, waypoints_text(mission).encode('utf-8'))


def parse_waypoints(text: str, source: str = '<text>') -> Mission:
    """Parse QGC WPL 110 text; row 0 must be home in frame 0.

    LF or CRLF, tabs or spaces, blank lines and '#' comment lines (as pymavlink writes) are
    accepted; rows must be numbered 0, 1, 2, ...
    """
    lines = [(n, line.strip()) for n, line in enumerate(text.splitlines(), start=1)]
    lines = [(n, line) for n, line in lines if line and not line.startswith('#')]
    if not lines or lines[0][1].split() != WPL_HEADER.split():
        raise _file_error(source, f'first line must be "{WPL_HEADER}"')
    rows = []
    for n, line in lines[1:]:
        fields = line.split()
        if len(fields) != 12:
            raise _file_error(source, f'line {n}: expected 12 fields, found {len(fields)}')
        try:
            index, _current, frame, command = (int(f) for f in fields[:4])
            values = [float(f) for f in fields[4:11]]
            autocontinue = int(fields[11])
        except ValueError as exc:
            raise _file_error(source, f'line {n}: {exc}') from exc
        if index != len(rows):
            raise _file_error(source, f'line {n}: index {index}, expected {len(rows)}')
        if autocontinue not in (0, 1):
            raise _file_error(source, f'line {n}: autocontinue must be 0 or 1')
        rows.append((n, frame, command, values, bool(autocontinue)))
    if not rows:
        raise _file_error(source, 'no home row')
    n, home_frame, _cmd, home_values, _ac = rows[0]
    if home_frame != MAV_FRAME_GLOBAL:
        raise _file_error(source, f'line {n}: home must be in frame 0 (AMSL), found {home_frame}')
    items = tuple(
        MissionItem(command=command, frame=frame, lat=v[4], lon=v[5], alt=v[6],
                    params=tuple(v[:4]), autocontinue=autocontinue)
        for _n, frame, command, v, autocontinue in rows[1:])
    return Mission(home_values[4], home_values[5], home_values[6], items)


def read_waypoints(path) -> Mission:
    """Read a QGC WPL 110 `.waypoints` file (home on row 0, CRLF tolerated)."""
    return parse_waypoints(_read_text(path), str(path))


# ---------------------------------------------------------------------------------------------
# QGC .plan (JSON)


def _json_number(value: float):
    return float(value) if math.isfinite(value) else None


def _plan_item(jump_id: int, item: MissionItem) -> dict:
    entry = {
        'autoContinue': bool(item.autocontinue),
        'command': int(item.command),
        'doJumpId': jump_id,
        'frame': int(item.frame),
        'params': [_json_number(float(p)) for p in item.params]
        + [_json_number(item.lat), _json_number(item.lon), _json_number(item.alt)],
        'type': 'SimpleItem',
    }
    altitude_mode = _ALTITUDE_MODE_BY_FRAME.get(item.frame)
    if altitude_mode is not None:
        entry['AMSLAltAboveTerrain'] = None
        entry['Altitude'] = _json_number(item.alt)
        entry['AltitudeMode'] = altitude_mode
    return entry


def _fence_entries(fences) -> dict:
    """QGC's geoFence lists: polygons and circles, each with its inclusion flag."""
    polygons, circles = [], []
    for fence in fences:
        if isinstance(fence, FenceCircle):
            circles.append({'circle': {'center': [float(fence.lat), float(fence.lon)],
                                       'radius': float(fence.radius_m)},
                            'inclusion': bool(fence.inclusion), 'version': 1})
        else:
            polygons.append({'inclusion': bool(fence.inclusion),
                             'polygon': [[float(lat), float(lon)] for lat, lon in fence.polygon],
                             'version': 1})
    return {'circles': circles, 'polygons': polygons, 'version': 2}


def plan_dict(mission: Mission, *, firmware: str = 'ardupilot', cruise_speed_m_s: float = 15.0,
              hover_speed_m_s: float = 5.0) -> dict:
    """The QGC .plan JSON object of `mission`, with its fence (`geoFence`: polygons and
    circles, exclusions with "inclusion": false) and rally points (`rallyPoints`: [lat, lon,
    altitude above home])."""
    if firmware not in FIRMWARE_TYPES:
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'firmware must be one of {sorted(FIRMWARE_TYPES)}, got {firmware!r}')
    frames = {item.frame for item in mission.items} & set(_ALTITUDE_MODE_BY_FRAME)
    global_mode = _ALTITUDE_MODE_BY_FRAME[frames.pop()] if len(frames) == 1 else 0
    return {
        'fileType': 'Plan',
        'geoFence': _fence_entries(mission.fence),
        'groundStation': 'vlpa',
        'mission': {
            'cruiseSpeed': cruise_speed_m_s,
            'firmwareType': FIRMWARE_TYPES[firmware],
            'globalPlanAltitudeMode': global_mode,
            'hoverSpeed': hover_speed_m_s,
            'items': [_plan_item(i, item) for i, item in enumerate(mission.items, start=1)],
            'plannedHomePosition': [mission.home_lat, mission.home_lon,
                                    _json_number(mission.home_alt_amsl)],
            'vehicleType': MAV_TYPE_QUADROTOR,
            'version': 2,
        },
        'rallyPoints': {'points': [[float(p.lat), float(p.lon), float(p.alt)]
                                   for p in mission.rally], 'version': 2},
        'version': 1,
    }


def write_plan(path, mission: Mission, *, firmware: str = 'ardupilot') -> None:
    """Write `mission` (with its fence and rally points) as a QGC .plan file, atomically."""
    text = json.dumps(plan_dict(mission, firmware=firmware), indent=4, allow_nan=False)
    atomic_write(path, (text + '\n').encode('utf-8'))


def _load_plan(path) -> dict:
    try:
        data = json.loads(_read_text(path))
    except json.JSONDecodeError as exc:
        raise _file_error(path, f'not JSON: {exc}') from exc
    if not isinstance(data, dict) or data.get('fileType') != 'Plan':
        raise _file_error(path, 'fileType must be "Plan"')
    return data


def _number(path, where: str, value) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _file_error(path, f'{where}: expected a number, found {value!r}')
    return float(value)


def _read_plan_item(path, index: int, entry) -> MissionItem:
    where = f'mission item {index}'
    if not isinstance(entry, dict):
        raise _file_error(path, f'{where}: expected an object')
    if entry.get('type') != 'SimpleItem':
        raise _file_error(path, f'{where}: type {entry.get("type")!r} is not supported '
                                '(only SimpleItem)')
    try:
        command, frame, params = entry['command'], entry['frame'], entry['params']
    except KeyError as exc:
        raise _file_error(path, f'{where}: missing {exc.args[0]!r}') from exc
    if not isinstance(command, int) or not isinstance(frame, int):
        raise _file_error(path, f'{where}: command and frame must be integers')
    if not isinstance(params, list) or len(params) != 7:
        raise _file_error(path, f'{where}: params must be a list of 7 numbers')
    values = [_number(path, where, p) for p in params]
    if frame == MAV_FRAME_MISSION:
        values[4:6] = [0.0 if math.isnan(v) else v for v in values[4:6]]
    autocontinue = entry.get('autoContinue', True)
    if not isinstance(autocontinue, bool):
        raise _file_error(path, f'{where}: autoContinue must be true or false')
    return MissionItem(command=command, frame=frame, lat=values[4], lon=values[5],
                       alt=values[6], params=tuple(values[:4]), autocontinue=autocontinue)


def read_plan(path) -> Mission:
    """Read a QGC .plan file (mission version 2, SimpleItems only) into a Mission."""
    data = _load_plan(path)
    mission = data.get('mission')
    if not isinstance(mission, dict) or mission.get('version') != 2:
        raise _file_error(path, 'a "mission" object of version 2 is required')
    home = mission.get('plannedHomePosition')
    if not isinstance(home, list) or len(home) != 3:
        raise _file_error(path, 'plannedHomePosition must be [lat, lon, alt_amsl]')
    home_lat, home_lon, home_alt = (_number(path, 'plannedHomePosition', v) for v in home)
    entries = mission.get('items')
    if not isinstance(entries, list):
        raise _file_error(path, 'mission "items" must be a list')
    items = tuple(_read_plan_item(path, i, entry) for i, entry in enumerate(entries, start=1))
    return Mission(home_lat, home_lon, home_alt, items)


def read_plan_geofence(path) -> tuple[Geofence | FenceCircle, ...]:
    """The fence of a QGC .plan file, polygons then circles (empty when it has none)."""
    fence = _load_plan(path).get('geoFence') or {}
    fences = []
    for i, entry in enumerate(fence.get('polygons', []), start=1):
        try:
            polygon = tuple((float(lat), float(lon)) for lat, lon in entry['polygon'])
            fences.append(Geofence(polygon, bool(entry.get('inclusion', True))))
        except (KeyError, TypeError, ValueError) as exc:
            raise _file_error(path, f'geoFence polygon {i}: {exc}') from exc
    for i, entry in enumerate(fence.get('circles', []), start=1):
        try:
            lat, lon = (float(v) for v in entry['circle']['center'])
            fences.append(FenceCircle(lat, lon, float(entry['circle']['radius']),
                                      bool(entry.get('inclusion', True))))
        except (KeyError, TypeError, ValueError) as exc:
            raise _file_error(path, f'geoFence circle {i}: {exc}') from exc
    return tuple(fences)


def read_plan_rally(path) -> tuple[RallyPoint, ...]:
    """The rally points of a QGC .plan file (empty when it has none)."""
    rally = _load_plan(path).get('rallyPoints') or {}
    try:
        return tuple(RallyPoint(*(float(v) for v in point))
                     for point in rally.get('points', []))
    except (TypeError, ValueError) as exc:
        raise _file_error(path, f'rallyPoints: {exc}') from exc


def read_mission_file(path) -> Mission:
    """Read a `.plan` or `.waypoints` (also `.txt` in WPL format) file, chosen by extension."""
    suffix = Path(path).suffix.lower()
    if suffix == '.plan':
        return read_plan(path)
    if suffix in ('.waypoints', '.txt'):
        return read_waypoints(path)
    raise _file_error(path, f'unknown mission file extension {suffix!r} '
                            '(expected .plan or .waypoints)')
