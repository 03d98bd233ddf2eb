"""Progress through a mission by target and distance, from the item the vehicle flies.

A mission's track is the ground distance along its items: each leg from the previous item's
position (home before the first) to the item's, plus the full circle length of an orbit
(NAV_LOITER_TURNS: 2 pi r x turns); RTL flies back to home, and items at 0, 0 (a LAND or RTL
without a position) stay where the vehicle is. The vehicle's own curves (the way it enters a
circle, its turns at corners) are not modelled, so the figures are those of the planned lines.

A target is done once the vehicle has moved on past the item that completes it (MISSION_CURRENT
beyond it), or has reached it when that item is a fly-over waypoint (MISSION_ITEM_REACHED):
an orbit is reached on arrival, before it is flown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vlpa_planning.geo import geodesic_distance_m

from vlpa_bridge.mission import (MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_RETURN_TO_LAUNCH,
                                 Mission)


@dataclass(frozen=True)
class Track:
    """positions: each item's position; line_m: the length of the line to it from the
    previous position; end_m: the distance flown when each item is done (its orbit too)."""

    positions: tuple[tuple[float, float], ...]
    line_m: tuple[float, ...]
    end_m: tuple[float, ...]
    total_m: float


@dataclass(frozen=True)
class TargetProgress:
    """done: positions in the visiting order of the targets done, in that order; next: the
    position in the visiting order of the target flown to now, None when none is left."""

    done: tuple[int, ...]
    next: int | None
    flown_m: float
    remaining_m: float


def mission_track(mission: Mission) -> Track:
    """The ground track of `mission`'s items, from home."""
    home = (mission.home_lat, mission.home_lon)
    here = home
    positions, lines, ends = [], [], []
    flown = 0.0
    for item in mission.items:
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            there = home
        elif item.lat == 0.0 and item.lon == 0.0:
            there = here
        else:
            there = (item.lat, item.lon)
        line = geodesic_distance_m(*here, *there)
        flown += line
        if item.command == MAV_CMD_NAV_LOITER_TURNS:
            flown += 2.0 * math.pi * abs(item.params[2]) * abs(item.params[0])
        positions.append(there)
        lines.append(line)
        ends.append(flown)
        here = there
    return Track(tuple(positions), tuple(lines), tuple(ends), flown)


def target_progress(mission: Mission, track: Track, current: int | None,
                    reached: int | None, position: tuple[float, float] | None = None
                    ) -> TargetProgress:
    """Targets done and the distance flown and left, while the vehicle flies item `current`
    (an index into mission.items; None: not started) having last reached item `reached`.
    `position` (lat, lon), when known, places the vehicle along the line to the current item
    (an orbit being flown counts as not yet flown: its progress round the circle is unknown)."""
    count = len(mission.items)
    flown = 0.0
    if current is not None and count > 0:
        current = min(max(current, 0), count - 1)
        flown = track.end_m[current - 1] if current > 0 else 0.0
        if position is not None:
            line = track.line_m[current]
            to_go = geodesic_distance_m(*position, *track.positions[current])
            flown += min(max(line - to_go, 0.0), line)
    done = []
    for k, item_index in enumerate(mission.target_items):
        passed = current is not None and current > item_index
        flown_over = reached is not None and reached >= item_index \
            and mission.items[item_index].command != MAV_CMD_NAV_LOITER_TURNS
        if passed or flown_over:
            done.append(k)
    left = sorted(set(range(len(mission.target_items))) - set(done))
    return TargetProgress(tuple(done), left[0] if left else None, flown,
                          max(0.0, track.total_m - flown))
