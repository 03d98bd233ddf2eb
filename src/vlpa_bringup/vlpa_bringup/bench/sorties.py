"""`vlpa bench sorties`: the sortie planner against the cut tour and PyVRP alone, same distances.

Scenes are `vlpa bench area`'s (lakes over ~12 % of the area, targets half in villages, home at
10 %, 5 px cells); the distances are the planner's own estimate (`planner.estimate_distances`:
grid path lengths to each target's nearest neighbours, straight lengths elsewhere), each
target's visit a 30 m orbit (2 pi r). The flight limit is a fifth of the closed tour through
every target (at least 2.5 times the farthest round trip), so a plan has about six sorties.

- `vlpa`: `sorties.plan_sorties` at each routing budget given (the shorter of the cut tour
  and PyVRP's plan started from it, stopped by a counted number of iterations; each sortie
  re-ordered), the TSP budget --tsp-budget-s;
- `cut tour`: one closed tour cut by Prins' split (`sorties.split_tour`), each sortie
  re-ordered (routing budget 0);
- `pyvrp`: PyVRP alone (the visits folded into the edges into each target, decimetres as
  integers), seed 1, for each time limit given; the longest is the gap column's reference.

Every plan is checked: each target once, each sortie within the limit.
"""
import argparse
import os
import platform
import time

import numpy as np

from vlpa_bringup.bench.area import (ORBIT_M, check, flight_limit, home_of, lakes, make_grid,
                                     pyvrp_plan, targets)
from vlpa_planning import planner, sorties

SCENES = ((2048, 300), (8192, 1000))


def scene(size: int, n: int, seed: int):
    """(distances with home at 0, visit lengths) of one generated area."""
    rng = np.random.default_rng(seed)
    grid = make_grid(size, lakes(size, rng))
    home = home_of(grid)
    dist, _exact = planner.estimate_distances(planner.search_for(grid),
                                              [home] + targets(grid, home, n, rng))
    return dist, np.full(n, sorties.orbit_length(ORBIT_M, 1.0))


def ours(dist, visit, limit, tsp_budget_s, routing_budget_s):
    plan = sorties.plan_sorties(dist, limit, visit, tsp_budget_s,
                                routing_budget_s=routing_budget_s)
    if plan.code != planner.PlanningCode.SUCCESS:
        raise RuntimeError(plan.message)
    return plan.sorties


def main(argv=None):
    parser = argparse.ArgumentParser(prog='vlpa bench sorties',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--routing-budgets', type=float, nargs='+', default=[1.0, 3.0, 10.0],
                        help='our routing budgets, s (0: the cut tour)')
    parser.add_argument('--tsp-budget-s', type=float, default=0.3, help='our TSP budget, s')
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
        runs = [('cut tour', lambda: ours(dist, visit, limit, args.tsp_budget_s, 0.0))]
        runs += [(f'vlpa {budget:g} s', lambda budget=budget: ours(
            dist, visit, limit, args.tsp_budget_s, budget)) for budget in args.routing_budgets]
        runs += [(f'pyvrp {seconds:g} s', lambda seconds=seconds: pyvrp_plan(
            dist, visit, limit, seconds)) for seconds in limits]
        for name, solve in runs:
            started = time.perf_counter()
            plan = solve()
            took = time.perf_counter() - started
            rows.append((name, took, len(plan), check(plan, n, dist, visit, limit)))
        reference = rows[-1][3]
        for solver, took, count, total in rows:
            print(f'| {size} | {n} | {limit / 1000:.2f} | {solver} | {took:.2f} | {count} | '
                  f'{total / 1000:.2f} | {100 * (total / reference - 1):+.2f} |', flush=True)
    return 0
