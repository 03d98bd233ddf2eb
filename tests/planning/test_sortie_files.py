"""Sorties from planning to files: each sortie's .waypoints, read back independently, is a
complete flight within the limit, legs and orbits counted, and the sorties visit every target
once."""
import math

import pytest
from nav_msgs.msg import Path
from sensor_msgs.msg import NavSatFix
from vlpa_interfaces.msg import MissionOptions, Route

from vlpa_bridge.builder import MissionOptions as BuildOptions
from vlpa_bridge.builder import build_mission
from vlpa_bridge.qgc_files import write_waypoints
from vlpa_planning import planner
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.conversions import (fill_route_geometry, flight_limit, path_to_latlon,
                                       pixel_path_length_m, sortie_path, sortie_ranges,
                                       visit_length)
from vlpa_planning.geo import GeoReference
from vlpa_planning.sorties import orbit_length

from sortie_readback import flight_length_m
from test_planner import HOME, _lake_grid, _targets

GEOREF = GeoReference(42.8845, -85.4235, 42.8776, -85.4141, 512, 512)


@pytest.mark.parametrize('fly_around, limit', [(True, 2500.0), (False, 1800.0)])
def test_every_sortie_file_is_a_flight_within_the_limit(tmp_path, fly_around, limit):
    grid = _lake_grid()
    targets = _targets(7, 25)
    options = MissionOptions(altitude_m=60.0, fly_around=fly_around, orbit_radius_m=15.0,
                             orbit_turns=2.0, return_home=True, land=True, max_flight_m=limit)
    visit = visit_length(options)
    assert visit == (orbit_length(15.0, 2.0) if fly_around else 0.0)
    order = planner.order_sorties(HOME, targets, grid, limit, [visit] * len(targets))
    assert order.code == PlanningCode.SUCCESS, order.message
    visiting = [order.targets_px[i] for i in order.order]
    refined = planner.refine_sorties(HOME, visiting, order.sortie_starts, grid, limit,
                                     [visit] * len(targets),
                                     lambda pts: pixel_path_length_m(pts, GEOREF),
                                     target_ids=order.order)
    assert refined.code == PlanningCode.SUCCESS, refined.message
    lat, lon = GEOREF.pixel_to_latlon(*HOME)
    route = Route(home=NavSatFix(latitude=lat, longitude=lon), order=list(order.order),
                  closed=True, options=options)
    fill_route_geometry(route, refined.legs, GEOREF, refined.sortie_starts)
    assert len(sortie_ranges(route)) == len(route.sortie_lengths_m) > 1
    build = BuildOptions(altitude_m=60.0, fly_around=fly_around, orbit_radius_m=15.0,
                         orbit_turns=2.0, return_home=True, land=True)
    visited = []
    for k, (first, end) in enumerate(sortie_ranges(route)):
        poses, indices = sortie_path(route, k)
        flight = path_to_latlon(Path(poses=poses), (lat, lon))
        mission = build_mission((lat, lon), flight, indices, build)
        path = tmp_path / f'mission_{k + 1}.waypoints'
        write_waypoints(path, mission)
        flown, centres, items = flight_length_m(path)
        assert flown <= limit + 0.01  # 1e-8 degree rounding in the file
        assert flown == pytest.approx(route.sortie_lengths_m[k], abs=0.01)
        assert len(centres) == (end - first if fly_around else 0)
        stops = [(it[1], it[2]) for it in items[1:]]
        for i in route.order[first:end]:
            t = GEOREF.pixel_to_latlon(*order.targets_px[i])
            assert any(math.dist(t, s) < 1e-7 for s in stops)
            visited.append(i)
    assert sorted(visited) == list(range(len(targets)))


def test_flight_limit_of_the_options():
    assert flight_limit(MissionOptions()) == 0.0
    assert flight_limit(MissionOptions(max_flight_m=12000.0)) == 12000.0
    for bad in (MissionOptions(max_flight_m=-1.0), MissionOptions(max_flight_m=math.inf),
                MissionOptions(max_flight_m=500.0, land=True, land_at_last_target=True)):
        with pytest.raises(PlanningError) as info:
            flight_limit(bad)
        assert info.value.code == PlanningCode.INVALID_INPUT
    assert visit_length(MissionOptions(fly_around=True, orbit_radius_m=10.0)) == \
        pytest.approx(2 * math.pi * 10.0)  # orbit_turns 0: one turn, as the bridge flies it
