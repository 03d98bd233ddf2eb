"""Sorties on an obstacle grid: ordering (order_sorties) and refinement (refine_sorties) keep
every flight within its limit as flown, legs and orbits counted, and name a target out of range.
"""

import math

import numpy as np
import pytest

from vlpa_planning import planner, sorties
from vlpa_planning.errors import PlanningCode, PlanningError

from test_planner import HOME, _lake_grid, _targets
from test_search import assert_collision_free


def _flown(grid, points) -> float:
    return sum(grid.ground_distance(a, b) for a, b in zip(points, points[1:]))


def _flights(result, count):
    """Per flight: its legs, cut out of result.legs by its number of targets (+ the return)."""
    ends = list(result.sortie_starts[1:]) + [count]
    flights, leg = [], 0
    for first, end in zip(result.sortie_starts, ends):
        flights.append(result.legs[leg:leg + end - first + 1])
        leg += end - first + 1
    assert leg == len(result.legs)
    return flights


@pytest.mark.parametrize('fly_around', [False, True])
def test_flights_within_the_limit_as_flown(fly_around):
    grid = _lake_grid()
    targets = _targets(3, 30)
    orbit = sorties.orbit_length(20.0, 2) if fly_around else 0.0
    visit = [orbit] * len(targets)
    limit = 2200.0
    order = planner.order_sorties(HOME, targets, grid, limit, visit)
    assert order.code == PlanningCode.SUCCESS, order.message
    assert sorted(order.order) == list(range(30)) and len(order.sortie_starts) > 1
    visiting = [order.targets_px[i] for i in order.order]
    refined = planner.refine_sorties(HOME, visiting, order.sortie_starts, grid, limit,
                                     [visit[i] for i in order.order], target_ids=order.order)
    assert refined.code == PlanningCode.SUCCESS, refined.message
    assert set(order.sortie_starts) <= set(refined.sortie_starts)  # only cuts added
    flights = _flights(refined, 30)
    assert len(flights) == len(refined.sortie_lengths)
    for flight, length, first in zip(flights, refined.sortie_lengths, refined.sortie_starts):
        assert flight[0][0] == HOME and flight[-1][-1] == HOME
        for leg in flight:
            assert_collision_free(grid, leg)
        targets_in = len(flight) - 1
        flown = sum(_flown(grid, leg) for leg in flight) + targets_in * orbit
        assert flown == pytest.approx(length)
        assert flown <= limit
        assert flight[0][-1] == visiting[first]


def test_refinement_cuts_a_flight_over_the_limit_keeping_its_order():
    grid = _lake_grid()
    targets = _targets(4, 12)
    one = planner.plan_route(HOME, targets, grid, True)
    trips = [2 * planner.plan_leg(grid, HOME, t).length for t in targets]
    limit = 1.05 * max(trips)
    assert one.total_length > limit
    refined = planner.refine_sorties(HOME, one.targets_px, [0], grid, limit,
                                     leg_length=lambda pts: _flown(grid, pts))
    assert refined.code == PlanningCode.SUCCESS, refined.message
    assert len(refined.sortie_starts) >= 2
    assert any('over the limit' in w for w in refined.warnings)
    assert max(refined.sortie_lengths) <= limit
    visited = [leg[-1] for leg in refined.legs if leg[-1] != HOME]
    assert visited == list(one.targets_px)


def test_a_target_out_of_range_is_named_with_its_length():
    grid = _lake_grid()
    near = [(80.0, 60.0), (90.0, 90.0)]
    far = (480.0, 480.0)
    there = planner.plan_leg(grid, HOME, far).length
    limit = 1.5 * there  # enough for the near ones, not for the far one's round trip
    order = planner.order_sorties(HOME, near + [far], grid, limit)
    assert order.code == PlanningCode.NO_VALID_PATH
    assert 'target 2 (' in order.message and 'target 0' not in order.message
    assert f'{there:.1f} from home' in order.message
    refined = planner.refine_sorties(HOME, near + [far], [0, 2], grid, limit, target_ids=[5, 6, 7])
    assert refined.code == PlanningCode.NO_VALID_PATH
    assert 'target 7 (' in refined.message and 'target 5' not in refined.message


def test_bad_sortie_arguments():
    grid = _lake_grid()
    targets = _targets(5, 4)
    for starts, limit in (([1], 1e4), ([0, 0], 1e4), ([0, 4], 1e4), ([0], 0.0),
                          ([0], math.nan)):
        with pytest.raises(PlanningError) as info:
            planner.refine_sorties(HOME, targets, starts, grid, limit)
        assert info.value.code == PlanningCode.INVALID_INPUT
    assert planner.order_sorties(HOME, [], grid, 1e4).code == PlanningCode.NO_VIAPOINTS_GIVEN
    assert np.isfinite(planner.order_sorties(HOME, targets, grid, 1e6).total_length)


def test_sorties_on_estimated_distances_are_corrected_to_the_limit(monkeypatch):
    """Beyond DENSE_MAX_WORK most distances are straight lower bounds: the chosen legs are
    searched exactly, and refinement keeps every flight within the limit as flown."""
    monkeypatch.setattr(planner, 'DENSE_MAX_WORK', 0)
    grid = _lake_grid()
    targets = _targets(8, 40)
    limit = 2000.0
    order = planner.order_sorties(HOME, targets, grid, limit, neighbours=3)
    assert order.code == PlanningCode.SUCCESS, order.message
    assert sorted(order.order) == list(range(40)) and len(order.sortie_starts) > 1
    visiting = [order.targets_px[i] for i in order.order]
    refined = planner.refine_sorties(HOME, visiting, order.sortie_starts, grid, limit,
                                     target_ids=order.order)
    assert refined.code == PlanningCode.SUCCESS, refined.message
    assert order.total_length == pytest.approx(refined.total_length, rel=0.02)
    for flight, length in zip(_flights(refined, 40), refined.sortie_lengths):
        assert sum(_flown(grid, leg) for leg in flight) == pytest.approx(length)
        assert length <= limit
