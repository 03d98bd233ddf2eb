"""Where a mission's home comes from: the rules of `home_source`, without a graph."""
import math

import pytest
from sensor_msgs.msg import NavSatFix, NavSatStatus
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import ErrorCode, HomePosition

from vlpa_bringup.home_source import HomeError, resolve_home


def _goal(**fields):
    return PlanMission.Goal(**fields)


def _fix(lat=42.88, lon=-85.41, status=NavSatStatus.STATUS_FIX):
    fix = NavSatFix(latitude=lat, longitude=lon, altitude=250.0)
    fix.status.status = status
    return fix


def test_the_tile_default_and_a_given_home_with_or_without_its_altitude():
    assert not resolve_home(_goal()).has_home
    home = resolve_home(_goal(has_home=True, home_lat=42.88, home_lon=-85.41))
    assert (home.has_home, home.lat, home.lon) == (True, 42.88, -85.41)
    assert math.isnan(home.alt_amsl_m)
    home = resolve_home(_goal(home_source='given', has_home=True, home_lat=1.0, home_lon=2.0,
                              has_home_alt=True, home_alt_amsl_m=259.0))
    assert home.alt_amsl_m == 259.0
    assert resolve_home(_goal(has_home_alt=True, home_alt_amsl_m=12.0)).alt_amsl_m == 12.0


def test_the_vehicle_home_brings_its_altitude_and_a_topic_fix_does_not():
    vehicle = HomePosition(latitude=42.5, longitude=-85.5, altitude_amsl_m=259.0)
    home = resolve_home(_goal(home_source='vehicle'), vehicle_home=vehicle)
    assert (home.lat, home.lon, home.alt_amsl_m) == (42.5, -85.5, 259.0)
    home = resolve_home(_goal(home_source='topic'), fix=_fix())
    assert (home.lat, home.lon) == (42.88, -85.41)
    assert math.isnan(home.alt_amsl_m), 'a NavSatFix altitude is ellipsoidal, not AMSL'


@pytest.mark.parametrize('goal, vehicle, fix, code, words', [
    (dict(home_source='vehicle'), None, None, ErrorCode.NOT_READY, 'no home from the vehicle'),
    (dict(home_source='topic'), None, None, ErrorCode.NOT_READY, 'no GPS fix'),
    (dict(home_source='topic'), None, _fix(status=NavSatStatus.STATUS_NO_FIX),
     ErrorCode.NOT_READY, 'no GPS fix'),
    (dict(home_source='topic'), None, _fix(lat=math.nan), ErrorCode.NOT_READY, 'no GPS fix'),
    (dict(home_source='given'), None, None, ErrorCode.INVALID_INPUT, 'needs has_home'),
    (dict(home_source='moon'), None, None, ErrorCode.INVALID_INPUT, 'must be one of'),
    (dict(has_home=True, home_lat=91.0), None, None, ErrorCode.INVALID_INPUT, 'WGS-84'),
    (dict(has_home_alt=True, home_alt_amsl_m=math.inf), None, None, ErrorCode.INVALID_INPUT,
     'not finite')])
def test_a_home_that_cannot_be_had_says_why(goal, vehicle, fix, code, words):
    with pytest.raises(HomeError) as caught:
        resolve_home(_goal(**goal), vehicle_home=vehicle, fix=fix)
    assert caught.value.code == code and words in caught.value.message
