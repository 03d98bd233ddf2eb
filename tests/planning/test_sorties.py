"""Sorties: every target once, each flight within its limit, Prins' split optimal for its tour
order, one flight when the limit allows, and a clear error for a target out of range."""

import itertools
import math

import numpy as np
import pytest

from vlpa_planning import sorties, tsp
from vlpa_planning.errors import PlanningCode, PlanningError


def _matrix(points):
    pts = np.asarray(points, np.float64)
    return np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))


def _random(n, seed, spread=1000.0):
    rng = np.random.default_rng(seed)
    return _matrix([(0.0, 0.0)] + [tuple(p) for p in rng.uniform(-spread, spread, (n, 2))])


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_every_target_once_and_every_sortie_within_the_limit(seed):
    dist = _random(60, seed)
    visit = np.full(60, sorties.orbit_length(30.0, 2))
    limit = 4000.0
    plan = sorties.plan_sorties(dist, limit, visit)
    assert plan.code == PlanningCode.SUCCESS, plan.message
    assert sorted(t for s in plan.sorties for t in s) == list(range(60))
    assert len(plan.sorties) > 1
    for part, length in zip(plan.sorties, plan.lengths):
        assert length == pytest.approx(sorties.sortie_length(dist, visit, part))
        assert length <= limit
    assert plan.total_length == pytest.approx(sum(plan.lengths))
    # at least as long as the single closed tour plus the visits; an orbit counts 2 pi r turns
    assert plan.total_length >= tsp.solve(dist, True).cost * 0.99 + visit.sum()
    assert sorties.orbit_length(30.0, 2) == pytest.approx(4 * math.pi * 30.0)


def test_split_is_the_best_cut_of_its_tour_order():
    dist = _random(9, 4)
    visit = np.linspace(0, 80, 9)
    tour = list(range(9))
    limit = 3500.0
    best = math.inf
    for cuts in itertools.product([False, True], repeat=8):
        parts, start = [], 0
        for k, cut in enumerate(cuts, 1):
            if cut:
                parts.append(tour[start:k])
                start = k
        parts.append(tour[start:])
        lengths = [sorties.sortie_length(dist, visit, p) for p in parts]
        if max(lengths) <= limit:
            best = min(best, sum(lengths))
    split = sorties.split_tour(dist, visit, tour, limit)
    assert [t for p in split for t in p] == tour
    assert sum(sorties.sortie_length(dist, visit, p) for p in split) == pytest.approx(best)


def test_a_generous_limit_gives_the_single_tour():
    dist = _random(20, 5)
    plan = sorties.plan_sorties(dist, 1e9)
    assert plan.code == PlanningCode.SUCCESS and len(plan.sorties) == 1
    assert plan.total_length == pytest.approx(tsp.solve(dist, True).cost)


def test_a_target_out_of_range_is_named_with_its_distance():
    dist = _matrix([(0, 0), (100, 0), (0, 900), (-50, 0)])
    plan = sorties.plan_sorties(dist, 1500.0, [0.0, 10.0, 0.0])
    assert plan.code == PlanningCode.NO_VALID_PATH and not plan.sorties
    assert 'target 1 (1810.0: 900.0 from home)' in plan.message
    assert 'target 0' not in plan.message and 'target 2' not in plan.message


def test_bad_arguments():
    dist = _random(3, 6)
    assert sorties.plan_sorties(dist[:1, :1], 10.0).code == PlanningCode.NO_VIAPOINTS_GIVEN
    for args in ((dist[:, :2], 10.0), (dist, 0.0), (dist, 10.0, [1.0]),
                 (dist, 10.0, [1.0, -1.0, 0.0]), (dist, 10.0, None, 0.3, 'auto', -1.0)):
        with pytest.raises(PlanningError) as info:
            sorties.plan_sorties(*args)
        assert info.value.code == PlanningCode.INVALID_INPUT


def test_many_short_flights_beat_the_cut_tour_and_repeat_exactly():
    """Flights of a quarter of the area's span from a corner: the cut of one tour zig-zags,
    a vehicle-routing plan (PyVRP) fans out; the same input gives the same plan."""
    rng = np.random.default_rng(8)
    dist = _matrix([(0.0, 0.0)] + [tuple(p) for p in rng.uniform(0, 4000, (150, 2))])
    limit = 2.6 * float(dist[0].max())
    plan = sorties.plan_sorties(dist, limit)
    assert plan.code == PlanningCode.SUCCESS and not plan.capped
    cut = sorties.split_tour(dist, np.zeros(150), tsp.solve(dist, True).order, limit)
    cut_length = sum(sorties.sortie_length(dist, np.zeros(150), p) for p in cut)
    assert plan.total_length < 0.95 * cut_length, (plan.total_length, cut_length)
    assert max(plan.lengths) <= limit
    assert sorties.plan_sorties(dist, limit).sorties == plan.sorties


def test_out_of_range_targets_are_counted_and_the_first_named():
    points = [(0, 0)] + [(5000 + k, 0) for k in range(25)] + [(10, 0)]
    plan = sorties.plan_sorties(_matrix(points), 1000.0)
    assert plan.code == PlanningCode.NO_VALID_PATH
    assert 'returns from target 0 (10000.0' in plan.message
    assert plan.message.endswith('and 5 more of 26') and 'target 25' not in plan.message


def test_the_longer_plan_is_kept_as_the_alternative():
    """PyVRP starts from the cut tour: the plan kept is never longer than the cut, and the other
    covers every target too; without a routing budget there is only the cut tour."""
    rng = np.random.default_rng(9)
    dist = _matrix([(0.0, 0.0)] + [tuple(p) for p in rng.uniform(0, 4000, (120, 2))])
    limit = 2.6 * float(dist[0].max())
    plan = sorties.plan_sorties(dist, limit)
    cut = sorties.plan_sorties(dist, limit, routing_budget_s=0.0)
    assert cut.alternative == () and len(plan.alternative) > 1
    assert sorted(t for part in plan.alternative for t in part) == list(range(120))
    other = sum(sorties.sortie_length(dist, np.zeros(120), p) for p in plan.alternative)
    assert plan.total_length <= other
    assert plan.total_length <= cut.total_length
    assert cut.sorties in (plan.sorties, plan.alternative)
