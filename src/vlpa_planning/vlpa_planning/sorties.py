"""Sorties: targets split into closed flights from home, each within a flight-length limit.

A sortie's length counts its legs as flown (the matrix entries: path lengths, home at index 0)
and the work at each target it visits (`visit_lengths`, e.g. `orbit_length` of a fly-around).
The closed tour through every target (`tsp.solve`) is the plan when it fits the limit: one
flight. Else two plans are made:
- that tour cut into consecutive runs by Prins' split (`split_tour`: the shortest path over
  the tour order in the graph whose edge i -> j is the sortie home, t(i+1) .. t(j), home, kept
  only when within the limit: the best cut of this order), each sortie re-ordered;
- PyVRP's (pyvrp.org: iterated local search for vehicle routing), the distance-constrained VRP
  with home as the depot, started from the cut tour, seeded and stopped by its iteration count
  (VRP_ITERATIONS_PER_S x the routing budget), so the same input gives the same plan (a
  wall-clock cap, tsp.CAP_FACTOR x that budget, is a safety net that says so: `capped`), each
  sortie re-ordered again.
The shorter is the plan; the other is kept as its alternative for callers that measure legs
again (`planner.order_sorties`). A sortie is re-ordered with its share of the TSP budget (at
least MIN_SHARE of it), and the shorter of that and its order is kept, so the limit still
holds.
"""

import math
from dataclasses import dataclass

import numpy as np
import pyvrp
from pyvrp.stop import MaxIterations, MaxRuntime, MultipleCriteria

from vlpa_planning import tsp
from vlpa_planning.errors import PlanningCode, PlanningError

NAMED = 20  # targets an error names one by one
DECIMETRES = 10.0  # PyVRP's integer distances
UNREACHABLE_M = 1e9
# PyVRP's iterations per second of routing budget: about what this machine (2 cores) runs from
# 300 to 2000 targets (1.5-2 ms each, started from the cut tour)
VRP_ITERATIONS_PER_S = 500
MIN_ITERATIONS = 20
ROUTING_BUDGET_S = 3.0
MIN_SHARE = 0.1  # of the TSP budget, for re-ordering one sortie
CAP_SLACK_S = 1.0
SEED = 1


@dataclass(frozen=True)
class SortiePlan:
    """sorties: per flight, the target indices (0-based, home excluded) in visiting order;
    lengths: per flight, its legs from and back to home plus its targets' visit lengths."""

    code: PlanningCode
    message: str
    sorties: tuple[tuple[int, ...], ...] = ()
    lengths: tuple[float, ...] = ()
    total_length: float = 0.0
    capped: bool = False  # a wall-clock cap cut a search short: may vary with machine load
    alternative: tuple[tuple[int, ...], ...] = ()  # the other plan made, longer (or ())


def orbit_length(radius: float, turns: float) -> float:
    """Ground length of `turns` full circles of `radius` around a target."""
    return 2.0 * math.pi * radius * turns


def sortie_length(dist: np.ndarray, visit: np.ndarray, targets) -> float:
    """home -> targets (0-based) -> home along `dist`, plus the targets' visit lengths."""
    nodes = [0] + [t + 1 for t in targets] + [0]
    return float(sum(dist[a, b] for a, b in zip(nodes, nodes[1:])) + visit[list(targets)].sum())


def split_tour(dist: np.ndarray, visit: np.ndarray, tour, limit: float) -> list[list[int]]:
    """Prins' split of `tour` (target indices) into consecutive sorties of length <= limit
    with the least total length; every target's own round trip must fit the limit."""
    n = len(tour)
    nodes = np.asarray(tour, np.int64) + 1
    best = np.full(n + 1, np.inf)
    best[0] = 0.0
    cut = np.zeros(n + 1, np.int64)
    for i in range(n):
        inner = 0.0
        for j in range(i, n):
            if j > i:
                inner += dist[nodes[j - 1], nodes[j]]
            inner += visit[tour[j]]
            length = dist[0, nodes[i]] + inner + dist[nodes[j], 0]
            if length > limit:
                break
            if best[i] + length < best[j + 1]:
                best[j + 1] = best[i] + length
                cut[j + 1] = i
    sorties, j = [], n
    while j > 0:
        sorties.append(list(tour[cut[j]:j]))
        j = cut[j]
    return sorties[::-1]


def plan_sorties(dist, limit: float, visit_lengths=None, time_budget_s: float = 0.3,
                 method: str = 'auto', routing_budget_s: float = ROUTING_BUDGET_S) -> SortiePlan:
    """Closed sorties from home (index 0 of the (N+1)x(N+1) symmetric matrix `dist`) covering
    every target once, each at most `limit` long. visit_lengths: per target (default 0).
    The closed tour through every target when it fits the limit (one flight); else the
    shorter of the cut tour and PyVRP's plan from it (none with routing_budget_s 0), each
    sortie re-ordered (module docstring). A target whose own round trip (there, its visit,
    back) exceeds the limit fails the call with NO_VALID_PATH naming it and that length; bad
    arguments raise PlanningError."""
    dist = np.asarray(dist, np.float64)
    n = dist.shape[0] - 1 if dist.ndim == 2 else -1
    if n < 0 or dist.shape != (n + 1, n + 1):
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'distance matrix must be square, got shape {dist.shape}')
    visit = np.zeros(n) if visit_lengths is None else np.asarray(visit_lengths, np.float64)
    if visit.shape != (n,) or not (visit >= 0).all() or not np.isfinite(visit).all():
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'{n} targets need {n} finite non-negative visit lengths')
    if not limit > 0:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'flight limit {limit} is not positive')
    if not routing_budget_s >= 0:
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'routing budget {routing_budget_s} s is negative')
    if n == 0:
        return SortiePlan(PlanningCode.NO_VIAPOINTS_GIVEN, 'no targets to visit')
    alone = dist[0, 1:] + visit + dist[1:, 0]
    far = [i for i in range(n) if not alone[i] <= limit]
    if far:
        named = ', '.join(f'target {i} ({alone[i]:.1f}: {dist[0, i + 1]:.1f} from home)'
                          for i in far[:NAMED])
        more = f' and {len(far) - NAMED} more of {n}' if len(far) > NAMED else ''
        return SortiePlan(PlanningCode.NO_VALID_PATH,
                          f'no flight of at most {limit:.1f} reaches and returns from '
                          f'{named}{more}')
    tour = tsp.solve(dist, True, method, time_budget_s)
    capped = tour.capped
    if tour.cost + visit.sum() <= limit:
        plans = [[list(tour.order)]]
    else:
        cut, capped_cut = _reordered(dist, visit, split_tour(dist, visit, tour.order, limit),
                                     time_budget_s, method)
        plans, capped = [cut], capped or capped_cut
        if routing_budget_s > 0:
            routed = _vrp(dist, visit, limit, cut, routing_budget_s)
            capped |= routed.capped
            if routed.sorties:
                again, capped_again = _reordered(dist, visit, routed.sorties, time_budget_s,
                                                 method)
                plans.append(again)
                capped |= capped_again
    totals = [sum(sortie_length(dist, visit, p) for p in plan) for plan in plans]
    order = sorted(range(len(plans)), key=totals.__getitem__)
    parts = plans[order[0]]
    lengths = [sortie_length(dist, visit, p) for p in parts]
    other = tuple(tuple(int(t) for t in p) for p in plans[order[1]]) if len(plans) > 1 else ()
    return SortiePlan(PlanningCode.SUCCESS,
                      f'{n} targets in {len(parts)} sortie(s) of at most {limit:.1f}, total '
                      f'{sum(lengths):.1f}', tuple(tuple(int(t) for t in p) for p in parts),
                      tuple(lengths), float(sum(lengths)), capped, other)


def _reordered(dist, visit, plan, time_budget_s: float, method: str):
    """(each sortie of `plan` in the shorter of its order and a TSP tour of it, capped): a
    sortie gets its share of the TSP budget, at least MIN_SHARE of it."""
    n = sum(len(part) for part in plan)
    parts, capped = [], False
    for part in plan:
        nodes = [0] + [t + 1 for t in part]
        share = max(MIN_SHARE, len(part) / n)
        own = tsp.solve(dist[np.ix_(nodes, nodes)], True, method, time_budget_s * share)
        capped |= own.capped
        parts.append(min((list(part), [part[i] for i in own.order]),
                         key=lambda p: sortie_length(dist, visit, p)))
    return parts, capped


@dataclass(frozen=True)
class _Routed:
    sorties: list[list[int]]
    capped: bool


def _vrp(dist: np.ndarray, visit: np.ndarray, limit: float, start, budget_s: float) -> _Routed:
    """PyVRP's plan from the sorties `start`: the distance-constrained VRP with a vehicle per
    target, each target's visit on the edges into it, in whole decimetres rounded up (so a plan
    within the limit in decimetres is within it in metres), for VRP_ITERATIONS_PER_S x the
    budget iterations; the wall clock stops it at tsp.CAP_FACTOR x the budget (capped). No
    sorties when it finds no plan within the limit."""
    n = dist.shape[0] - 1
    into = np.concatenate([[0.0], visit])
    edges = dist + into[None, :]
    edges[~np.isfinite(edges)] = UNREACHABLE_M
    matrix = np.ceil(edges * DECIMETRES).astype(np.int64)
    np.fill_diagonal(matrix, 0)
    data = pyvrp.ProblemData(
        locations=[pyvrp.Location(0, 0) for _ in range(n + 1)],
        clients=[pyvrp.Client(k + 1) for k in range(n)], depots=[pyvrp.Depot(0)],
        vehicle_types=[pyvrp.VehicleType(num_available=n,
                                         max_distance=int(math.floor(limit * DECIMETRES)))],
        distance_matrices=[matrix], duration_matrices=[np.zeros_like(matrix)])
    iterations = max(MIN_ITERATIONS, int(VRP_ITERATIONS_PER_S * budget_s))
    stop = MultipleCriteria([MaxIterations(iterations),
                             MaxRuntime(tsp.CAP_FACTOR * budget_s + CAP_SLACK_S)])
    # a route's visits are client numbers from 0, as the routes found report them (idx)
    initial = pyvrp.Solution(data, [list(part) for part in start])
    result = pyvrp.solve(data, stop=stop, seed=SEED, display=False, initial_solution=initial)
    capped = result.num_iterations < iterations
    if not result.best.is_feasible():
        return _Routed([], capped)
    return _Routed([[a.idx for a in route if a.is_client()] for route in result.best.routes()],
                   capped)
