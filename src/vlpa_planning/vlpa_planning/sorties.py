"""Sorties: targets split into closed flights from home, each within a flight-length limit.

A sortie's length counts its legs as flown (the matrix entries: path lengths, home at index 0)
and the work at each target it visits (`visit_lengths`, e.g. `orbit_length` of a fly-around).
One closed tour through every target (`tsp.solve`, the giant tour) is cut into consecutive
runs by Prins' split: the shortest path over the tour order in the graph whose edge i -> j is
the sortie home, t(i+1) .. t(j), home, kept only when that sortie is within the limit; that
is the best cut of this order into feasible sorties (least total length). Each sortie is then
ordered again on its own (the shorter of that and its order in the tour is kept, so the
limit still holds). Cost: the TSP, then O(N * s) for the split, s the most targets a sortie
can hold.
"""

import math
from dataclasses import dataclass

import numpy as np

from vlpa_planning import tsp
from vlpa_planning.errors import PlanningCode, PlanningError


@dataclass(frozen=True)
class SortiePlan:
    """sorties: per flight, the target indices (0-based, home excluded) in visiting order;
    lengths: per flight, its legs from and back to home plus its targets' visit lengths."""

    code: PlanningCode
    message: str
    sorties: tuple[tuple[int, ...], ...] = ()
    lengths: tuple[float, ...] = ()
    total_length: float = 0.0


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
                 method: str = 'auto') -> SortiePlan:
    """Closed sorties from home (index 0 of the (N+1)x(N+1) symmetric matrix `dist`) covering
    every target once, each at most `limit` long. visit_lengths: per target (default 0).
    A target whose own round trip (there, its visit, back) exceeds the limit fails the call
    with NO_VALID_PATH naming it and that length; bad arguments raise PlanningError."""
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
    if n == 0:
        return SortiePlan(PlanningCode.NO_VIAPOINTS_GIVEN, 'no targets to visit')
    alone = dist[0, 1:] + visit + dist[1:, 0]
    far = [i for i in range(n) if not alone[i] <= limit]
    if far:
        named = ', '.join(f'target {i} ({alone[i]:.1f}: {dist[0, i + 1]:.1f} from home)'
                          for i in far)
        return SortiePlan(PlanningCode.NO_VALID_PATH,
                          f'no flight of at most {limit:.1f} reaches and returns from {named}')
    tour = tsp.solve(dist, True, method, time_budget_s).order
    sorties, lengths = [], []
    for part in split_tour(dist, visit, tour, limit):
        nodes = [0] + [t + 1 for t in part]
        own = [part[i] for i in tsp.solve(dist[np.ix_(nodes, nodes)], True, method,
                                          time_budget_s).order]
        part = min((part, own), key=lambda p: sortie_length(dist, visit, p))
        sorties.append(tuple(int(t) for t in part))
        lengths.append(sortie_length(dist, visit, part))
    return SortiePlan(PlanningCode.SUCCESS,
                      f'{n} targets in {len(sorties)} sortie(s) of at most {limit:.1f}, total '
                      f'{sum(lengths):.1f}', tuple(sorties), tuple(lengths), float(sum(lengths)))
