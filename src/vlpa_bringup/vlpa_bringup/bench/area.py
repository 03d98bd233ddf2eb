"""`vlpa bench area`: planning over whole areas (2048 to 16384 px square), sparse against dense,
one flight or sorties against a reference.

Scenes are made here: lakes as wobbly 28-vertex polygons (as `vlpa_perception.synthetic` draws
them) over about 12 % of the area, from ponds of size/256 px to lakes of size/24 px radius; the
grid is built from them as the nodes build it (polygons, a 5 m safety margin, 5 px cells,
1.5 x 1.47 m/px); targets half in villages (clusters) and half scattered, on free cells; home
at (10 %, 10 %). Each run plans in a fresh process (so its peak RSS is its own) and prints the
time of each stage: grid (`ObstacleGrid.from_obstacles`), distances
(`planner.estimate_distances` alone), order (`planner.order_targets`, or `order_sorties`:
distances again on the planner's own search, TSP or sorties, lower bounds corrected,
re-order), refine (`planner.refine_route` or `refine_sorties`), total = order + refine, the
refined length, the cells the distance searches settled and the refined segments that touch
an obstacle (coll, must be 0).
Kinds: `dense` is the all-pairs matrix (`neighbours=None`, the path before sparse distances),
run only where it finishes in reasonable time; `sparse` is the default (`planner.NEIGHBOURS`
nearest), one closed tour; `sorties` (with --sorties) is sparse with a flight limit of a fifth
of the tour (at least 2.5 x the farthest round trip) and a 30 m orbit at each target, its
length counting the orbits, and its gap taken against PyVRP run alone for --reference-s on the
same distances as ours (`planner.sortie_distances`), its legs then searched where those are
estimates, so both are measured as flown.
"""

import argparse
import math
import multiprocessing
import os
import platform
import resource
import statistics
import time

import numpy as np

from vlpa_planning import planner, sorties, tsp
from vlpa_planning.astar import GridSearch
from vlpa_planning.errors import PlanningCode
from vlpa_planning.grid import ObstacleGrid

CELL_PX = 5.0
METRES_PER_PX = (1.5, 1.47)
MARGIN_M = 5.0  # the nodes' default safety_margin_m
LAKE_SHARE = 0.12
ORBIT_M = 30.0
DECIMETRES = 10.0  # PyVRP's integer distances
# (size px, targets, run dense too)
FULL = ((2048, 100, True), (2048, 300, True), (8192, 300, False), (8192, 1000, False),
        (8192, 2000, False), (16384, 1000, False), (16384, 2000, False))
QUICK = ((2048, 100, True), (2048, 300, True), (8192, 1000, False))


def lakes(size: int, rng) -> list[np.ndarray]:
    """Lake polygons (pixel points) until their discs' area reaches LAKE_SHARE of the map."""
    polygons, area = [], 0.0
    angles = np.linspace(0.0, 2.0 * math.pi, 28, endpoint=False)
    while area < LAKE_SHARE * size * size:
        radius = math.exp(rng.uniform(math.log(size / 256), math.log(size / 24)))
        cx, cy = rng.random(2) * size
        wobble = 1.0 + 0.25 * np.sin(angles * rng.integers(2, 4) + rng.uniform(0, 6))
        wobble += rng.normal(0, 0.05, angles.size)
        polygons.append(np.column_stack([cx + radius * wobble * np.cos(angles),
                                         cy + radius * wobble * np.sin(angles)]))
        area += math.pi * radius * radius
    return polygons


def make_grid(size: int, polygons) -> ObstacleGrid:
    return ObstacleGrid.from_obstacles(size, size, CELL_PX, polygons=polygons,
                                       margin_m=MARGIN_M, metres_per_px=METRES_PER_PX)


def home_of(grid: ObstacleGrid) -> tuple[float, float]:
    """The first free point on the diagonal from (10 %, 10 %)."""
    size = grid.width_px
    return next(p for p in ((size * 0.1 + d, size * 0.1 + d) for d in range(0, size, 7))
                if grid.is_free(*p))


def targets(grid: ObstacleGrid, home, n: int, rng) -> list[tuple[float, float]]:
    """n points reachable from home, half around n / 20 village centres, half anywhere."""
    size = grid.width_px
    region = planner.search_for(grid).components_of([home])[0]
    centres = rng.random((max(1, n // 20), 2)) * size
    out = []
    while len(out) < n:
        if len(out) % 2:
            p = rng.random(2) * size
        else:
            p = centres[rng.integers(len(centres))] + rng.normal(0, size / 100, 2)
        if grid.in_map(*p) and planner.search_for(grid).components_of([p])[0] == region:
            out.append((float(p[0]), float(p[1])))
    return out


def flight_limit(dist, visit) -> float:
    """A fifth of the closed tour with its visits, at least 2.5 x the farthest round trip."""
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


def pyvrp_plan(dist, visit, limit, seconds):
    """PyVRP alone for `seconds` (seed 1): the visits folded into the edges into each target,
    decimetres as integers; the sorties as target indices."""
    from pyvrp import Model
    from pyvrp.stop import MaxRuntime
    n = dist.shape[0] - 1
    model = Model()
    locations = [model.add_location(x=0, y=0) for _ in range(n + 1)]
    model.add_depot(locations[0])
    for location in locations[1:]:
        model.add_client(location)
    model.add_vehicle_type(num_available=n, max_distance=int(limit * DECIMETRES))
    into = np.concatenate([[0.0], visit])
    edges = dist + into[None, :]
    edges[~np.isfinite(edges)] = sorties.UNREACHABLE_M
    edges = np.floor(edges * DECIMETRES).astype(np.int64)
    for i, a in enumerate(locations):
        for j, b in enumerate(locations):
            if i != j:
                model.add_edge(a, b, distance=int(edges[i, j]))
    result = model.solve(stop=MaxRuntime(seconds), seed=1, display=False)
    if not result.is_feasible():
        raise RuntimeError('PyVRP found no feasible plan')
    # a route's activities: its depots and clients, a client's idx counting clients from 0
    return tuple(tuple(a.idx for a in route if a.is_client()) for route in result.best.routes())


def _plan(size: int, n: int, seed: int, neighbours, budget_s: float,
          reference_s: float = 0.0) -> dict:
    """One scene planned; with reference_s, as sorties and against PyVRP for that long."""
    rng = np.random.default_rng(seed)
    polygons = lakes(size, rng)
    t0 = time.perf_counter()
    grid = make_grid(size, polygons)
    t_grid = time.perf_counter() - t0
    home = home_of(grid)
    pts = targets(grid, home, n, rng)
    apart = GridSearch(grid)  # not the planner's, whose matrix cache would hide the cost
    t0 = time.perf_counter()
    dist, _exact = planner.estimate_distances(apart, [home] + pts, neighbours=neighbours)
    t_dist = time.perf_counter() - t0
    settled = apart.cells_settled
    search = planner.search_for(grid)
    visit = np.full(n, sorties.orbit_length(ORBIT_M, 1.0)) if reference_s else np.zeros(n)
    limit = flight_limit(dist, visit) if reference_s else 0.0
    t0 = time.perf_counter()
    if reference_s:
        order = planner.order_sorties(home, pts, grid, limit, visit, budget_s,
                                      neighbours=neighbours)
    else:
        order = planner.order_targets(home, pts, grid, True, budget_s, neighbours=neighbours)
    t_order = time.perf_counter() - t0
    if order.code != PlanningCode.SUCCESS:
        raise RuntimeError(f'{size} px, {n} targets: {order.code.name} {order.message}')
    ordered = [order.targets_px[i] for i in order.order]
    t0 = time.perf_counter()
    if reference_s:
        refined = planner.refine_sorties(home, ordered, order.sortie_starts, grid, limit,
                                         visit[list(order.order)], target_ids=order.order)
    else:
        refined = planner.refine_route(home, ordered, grid, True, target_ids=order.order)
    t_refine = time.perf_counter() - t0
    if refined.code != PlanningCode.SUCCESS:
        raise RuntimeError(f'{size} px, {n} targets: {refined.code.name} {refined.message}')
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20
    blocked = sum(not search.line_clear(a, b) for leg in refined.legs
                  for a, b in zip(leg, leg[1:]))
    out = dict(grid=t_grid, dist=t_dist, order=t_order, refine=t_refine,
               total=t_order + t_refine, length=refined.total_length + visit.sum(),
               estimate=order.total_length, settled=settled, blocked=blocked,
               lake_share=float(grid.occupied.mean()), rss=rss,
               sorties=len(refined.sortie_starts) or 1, over=0, reference=0.0)
    if reference_s:
        out['over'] = sum(length > limit * (1 + 1e-9) for length in refined.sortie_lengths)
        stops = [home] + pts
        ours, known = planner.sortie_distances(search, stops)
        plan = pyvrp_plan(ours, visit, limit, reference_s)
        check(plan, n, ours, visit, limit)
        flown = 0.0  # the reference as flown: its legs searched where the estimate guessed
        for part in plan:
            nodes = [0] + [t + 1 for t in part] + [0]
            flown += sum(ours[a, b] if known[a, b] else search.astar(stops[a], stops[b]).length
                         for a, b in zip(nodes, nodes[1:]))
        out['reference'] = flown + visit.sum()
    return out


def _child(conn, *args):
    try:
        conn.send(_plan(*args))
    except Exception as exc:  # noqa: BLE001 - reported by the parent as the run's result
        conn.send(f'{type(exc).__name__}: {exc}')
    conn.close()


def run_once(size: int, n: int, seed: int, neighbours, budget_s: float,
             reference_s: float = 0.0) -> dict:
    """One `_plan` in a process of its own (its own peak RSS, in GiB, and no shared caches),
    forked from a fresh server: a fork of the caller would inherit its ROS objects (a test
    process's), which the child's garbage collector then finalises, and rclpy crashes there."""
    ctx = multiprocessing.get_context('forkserver')
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child,
                       args=(child, size, n, seed, neighbours, budget_s, reference_s))
    proc.start()
    child.close()
    result = parent.recv()
    proc.join()
    if isinstance(result, str):
        raise RuntimeError(result)
    return result


def _row(size, n, kind, runs, ref):
    med = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
    ref = med['reference'] or ref
    gap = f'{100 * (med["length"] / ref - 1):+7.2f}' if ref else f'{"":>7}'
    return (f'{size:>5} {n:>5} {kind:>7} {med["grid"]:>6.2f} {med["dist"]:>7.2f} '
            f'{med["order"]:>7.2f} {med["refine"]:>7.2f} {med["total"]:>7.2f} '
            f'{med["rss"]:>6.2f} {med["length"] / 1000:>9.2f} {gap} '
            f'{med["settled"] / 1e6:>9.1f} {med["blocked"]:>4} {med["sorties"]:>7g} '
            f'{med["over"]:>4g}')


def main(argv=None):
    parser = argparse.ArgumentParser(prog='vlpa bench area', description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='2048 px with 100 and 300 targets, 8192 px with 1000')
    parser.add_argument('--repeats', type=int, default=1,
                        help='runs per scene and kind (the median is printed)')
    parser.add_argument('--tsp-budget-s', type=float, default=1.0,
                        help='TSP time cap per solve (s)')
    parser.add_argument('--neighbours', type=int, default=planner.NEIGHBOURS,
                        help='nearest neighbours searched per target (sparse)')
    parser.add_argument('--no-dense', action='store_true', help='skip the dense runs')
    parser.add_argument('--sorties', action='store_true',
                        help='plan each scene as sorties too, against a PyVRP reference')
    parser.add_argument('--reference-s', type=float, default=60.0,
                        help="PyVRP's time limit for the sorties' reference (s)")
    parser.add_argument('--scenes', nargs='+', metavar='PX:N',
                        help='scenes to plan instead of the built-in ones, e.g. 16384:2000')
    args = parser.parse_args(argv)
    print(f'machine: {platform.platform()}, {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cpus, python {platform.python_version()}, load '
          f'{os.getloadavg()[0]:.1f}')
    t0 = time.perf_counter()
    planner.warm_up()
    print(f'warm-up: {(time.perf_counter() - t0) * 1e3:.0f} ms; closed tours, '
          f'{CELL_PX:g} px cells, {MARGIN_M:g} m margin, TSP budget {args.tsp_budget_s} s, '
          f'sparse k = {args.neighbours} (dense either way up to {planner.DENSE_MAX_WORK:.0e} '
          f'points x cells); times s, rss GiB (peak of the run\'s process), gap % against '
          f'dense (sorties: against PyVRP {args.reference_s:g} s), over: sorties over the limit')
    print(f'{"px":>5} {"N":>5} {"kind":>7} {"grid":>6} {"dist":>7} {"order":>7} {"refine":>7} '
          f'{"total":>7} {"rss":>6} {"length_km":>9} {"gap%":>7} {"settled_M":>9} {"coll":>4} '
          f'{"sorties":>7} {"over":>4}')
    scenes = [(int(px), int(n), False) for px, n in (s.split(':') for s in args.scenes)] \
        if args.scenes else QUICK if args.quick else FULL
    for size, n, dense in scenes:
        ref = None
        kinds = [('sparse', args.neighbours, 0.0)]
        if dense and not args.no_dense:
            kinds.insert(0, ('dense', None, 0.0))
        if args.sorties:
            kinds.append(('sorties', args.neighbours, args.reference_s))
        for kind, neighbours, reference_s in kinds:
            runs = [run_once(size, n, seed, neighbours, args.tsp_budget_s, reference_s)
                    for seed in [size + n] * args.repeats]
            if kind == 'dense':
                ref = statistics.median(r['length'] for r in runs)
            print(_row(size, n, kind, runs, ref if kind != 'sorties' else None), flush=True)
        if not dense:
            cells = math.ceil(size / CELL_PX) ** 2
            print(f'{size:>5} {n:>5} {"dense":>7} skipped: one near-full-grid search per '
                  f'target, about {n * cells / 1e9:.1f} G cells')
    return 0
