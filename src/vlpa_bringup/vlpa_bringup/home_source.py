"""Where a mission's home comes from (the goal's `home_source`): the tile, the goal, the vehicle's
HOME_POSITION, or a NavSatFix topic the robot already has. Plain data in, a Home out."""
from __future__ import annotations

import math
from dataclasses import dataclass

from vlpa_interfaces.msg import ErrorCode

SOURCES = ('', 'tile', 'given', 'vehicle', 'topic')


@dataclass(frozen=True)
class Home:
    """has_home false: the tile default ((10 %, 10 %), decided by the pointing node)."""
    has_home: bool = False
    lat: float = 0.0
    lon: float = 0.0
    alt_amsl_m: float = math.nan  # NaN: unknown


class HomeError(Exception):
    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


def _given(goal) -> Home:
    alt = goal.home_alt_amsl_m if goal.has_home_alt else math.nan
    if goal.has_home_alt and not math.isfinite(alt):
        raise HomeError(ErrorCode.INVALID_INPUT, f'home altitude {alt} is not finite')
    if not goal.has_home:
        return Home(alt_amsl_m=alt)
    if not (math.isfinite(goal.home_lat) and math.isfinite(goal.home_lon)
            and -90.0 <= goal.home_lat <= 90.0 and -180.0 <= goal.home_lon <= 180.0):
        raise HomeError(ErrorCode.INVALID_INPUT,
                        f'home ({goal.home_lat}, {goal.home_lon}) is not a WGS-84 position')
    return Home(True, goal.home_lat, goal.home_lon, alt)


def resolve_home(goal, vehicle_home=None, fix=None) -> Home:
    """The home of `goal` (a PlanMission goal). `vehicle_home`: the latest HomePosition from
    the bridge, or None; `fix`: the latest NavSatFix on the home topic, or None. HomeError
    (NOT_READY, INVALID_INPUT) says what is missing."""
    source = goal.home_source
    if source not in SOURCES:
        raise HomeError(ErrorCode.INVALID_INPUT, f'home_source must be one of '
                        f'{", ".join(s for s in SOURCES if s)}, got {source!r}')
    if source == 'given' and not goal.has_home:
        raise HomeError(ErrorCode.INVALID_INPUT, 'home_source "given" needs has_home and '
                        'home_lat/home_lon')
    if source in ('', 'tile', 'given'):
        return _given(goal)
    if source == 'vehicle':
        if vehicle_home is None:
            raise HomeError(ErrorCode.NOT_READY, 'no home from the vehicle yet (the bridge '
                            'publishes its HOME_POSITION on vehicle/home once connected)')
        alt = vehicle_home.altitude_amsl_m
        return Home(True, vehicle_home.latitude, vehicle_home.longitude,
                    alt if math.isfinite(alt) else math.nan)
    if fix is None or fix.status.status < 0 or not (math.isfinite(fix.latitude)
                                                    and math.isfinite(fix.longitude)):
        raise HomeError(ErrorCode.NOT_READY, 'no GPS fix on the home topic (home_fix: remap it '
                        'to the robot\'s sensor_msgs/NavSatFix)')
    # NavSatFix altitudes are above the ellipsoid, not sea level: the AMSL altitude stays unknown.
    return Home(True, fix.latitude, fix.longitude, math.nan)
