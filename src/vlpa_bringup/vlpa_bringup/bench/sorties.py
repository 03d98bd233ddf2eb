"""`vlpa bench sorties`: the sortie planner against the cut tour and PyVRP alone, same distances.

Scenes are `vlpa bench area`'s (lakes over ~12 % of the area, targets half in villages, home at
10 %, 5 px cells); the distances are the planner's own estimate (`planner.estimate_distances`:
grid path lengths to each target's nearest neighbours, straight lengths elsewhere), each
target's visit a 30 m orbit (2 pi r). The flight limit is a fifth of the closed tour through
every target (at least 2.5 times the farthest round trip), so a plan has about six sorties.

- `vlpa`: `sorties.plan_sorties` at each budget given (the shorter of PyVRP's plan, stopped
  by a counted number of iterations, and the cut tour; each sortie re-ordered);
- `cut tour`: the planner before PyVRP: one closed tour cut by Prins' split
  (`sorties.split_tour`), each sortie re-ordered, at the same budgets;
- `pyvrp`: PyVRP alone (the visits folded into the edges into each target, decimetres as
  integers), seed 1, for each time limit given; the longest is the gap column's reference.

Every plan is checked: each target once, each sortie within the limit.
"""
import argparse
import os
import platform
import time

import numpy as np

from vlpa_bringup.bench.area import lakes, make_grid, targets
from vlpa_planning import planner, sorties, tsp

ORBIT_M = 30.0
SCENES = ((2048, 300), (8192, 1000))
SCALE = 10.0  # PyVRP's integer distances: decimetres


def scene(size: int, n: int, seed: int):
    """(distances with home at 0, visit lengths) of one generated area."""
    rng = np.random.default_rng(seed)
    grid = make_grid(size, lakes(size, rng))
    home = next(p for p in ((size * 0.1 + d, size * 0.1 + d) for d in range(0, size, 7))
                if grid.is_free(*p))
    dist, _exact = planner.estimate_distances(planner.search_for(grid),
                                              [home] + targets(grid, home, n, rng))
    return dist, np.full(n, sorties.orbit_length(ORBIT_M, 1.0))


def flight_limit(dist, visit) -> float:
    tour = tsp.solve(dist, True, 'auto', 1.0)
    alone = dist[0, 1:] + visit + dist[1:, 0]
    return max((tour.cost + visit.sum()) / 5.0, 2.5 * float(alone.max()))


def check(plan, n: int, dist, visit, limit: float) -> float:
    """The plan's total length; AssertionError if a target is missed or twice, or a sortie
    is over the limit."""
    seen = sorted(t for part in plan for t in part)
    assert seen == list(range(n)), 'each target once'
    lengths = [sorties.sortie_length(dist, visit, part) for part in plan]
    assert max(lengths) <= limit * (1 + 1e-9), f'a sortie of {max(lengths):.1f} > {limit:.1f}'
    return float(sum(lengths))


def ours(dist, visit, limit, budget_s):
    plan = sorties.plan_sorties(dist, limit, visit, budget_s)
    if plan.code != planner.PlanningCode.SUCCESS:
        raise RuntimeError(plan.message)
    return plan.sorties


def cut_tour(dist, visit, limit, budget_s):
    return sorties.plan_sorties(dist, limit, visit, budget_s, routing=False).sorties


def pyvrp_plan(dist, visit, limit, seconds):
    from pyvrp import Model
    from pyvrp.stop import MaxRuntime
    n = dist.shape[0] - 1
    model = Model()
    locations = [model.add_location(x=0, y=0) for _ in range(n + 1)]
    model.add_depot(locations[0])
    for location in locations[1:]:
        model.add_client(location)
    model.add_vehicle_type(num_available=n, max_distance=int(limit * SCALE))
    into = np.concatenate([[0.0], visit])
    edges = np.floor((dist + into[None, :]) * SCALE).astype(np.int64)
    for i, a in enumerate(locations):
        for j, b in enumerate(locations):
            if i != j:
                model.add_edge(a, b, distance=int(edges[i, j]))
    result = model.solve(stop=MaxRuntime(seconds), seed=1, display=False)
    if not result.is_feasible():
        raise RuntimeError('PyVRP found no feasible plan')
    # a route's activities: its depots and clients, a client's idx counting clients from 0
    return tuple(tuple(a.idx for a in route if a.is_client()) for route in result.best.routes())


def main(argv=None):
    parser = argparse.ArgumentParser(prog='vlpa bench sorties',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--budgets', type=float, nargs='+', default=[0.3, 1.0],
                        help='our TSP budgets, s')
    parser.add_argument('--pyvrp', type=float, nargs='+', default=[1.0, 10.0, 60.0],
                        help="PyVRP's time limits, s (the last is the reference)")
    parser.add_argument('--quick', action='store_true', help='the 2048 px scene only')
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args(argv)
    print(f'# vlpa sorties bench: {platform.node()}, {os.cpu_count()} cores, load '
          f'{os.getloadavg()[0]:.1f}; {ORBIT_M:g} m orbits, limit = tour / 5')
    planner.warm_up()
    limits = args.pyvrp
    print('| px | N | limit km | solver | time s | sorties | total km | gap % |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- |')
    for size, n in SCENES[:1] if args.quick else SCENES:
        dist, visit = scene(size, n, args.seed + size + n)
        limit = flight_limit(dist, visit)
        rows = []
        for name, solve, budgets in (('vlpa', ours, args.budgets),
                                     ('cut tour', cut_tour, args.budgets),
                                     ('pyvrp', pyvrp_plan, limits)):
            for budget in budgets:
                started = time.perf_counter()
                plan = solve(dist, visit, limit, budget)
                took = time.perf_counter() - started
                rows.append((f'{name} {budget:g} s', took, len(plan),
                             check(plan, n, dist, visit, limit)))
        reference = rows[-1][3]
        for solver, took, count, total in rows:
            print(f'| {size} | {n} | {limit / 1000:.2f} | {solver} | {took:.2f} | {count} | '
                  f'{total / 1000:.2f} | {100 * (total / reference - 1):+.2f} |', flush=True)
    return 0
