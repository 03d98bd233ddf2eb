"""`vlpa bench area`: planning over whole areas (2048 to 16384 px square), sparse against dense.

Scenes are made here: lakes as wobbly 28-vertex polygons (as `vlpa_perception.synthetic` draws
them) over about 12 % of the area, from ponds of size/256 px to lakes of size/24 px radius,
rasterised with OpenCV into one mask for the grid (5 px cells, 1.5 x 1.47 m/px); targets half
in villages (clusters) and half scattered, on free cells; home at (10 %, 10 %). Each run plans
a closed tour in a fresh process (so its peak RSS is its own) and prints the time of each
stage: grid (`ObstacleGrid.from_obstacles`), distances (`planner.estimate_distances` alone),
order (`planner.order_targets`: distances again on the planner's own search, TSP, lower
bounds corrected, re-order), refine (`planner.refine_route`), total = order + refine, the
refined length, the cells the distance searches settled and the refined segments that touch
an obstacle (coll, must be 0).
`dense` is today's all-pairs matrix (`neighbours=None`), run only where it finishes in
reasonable time; `sparse` is the default (`planner.NEIGHBOURS` nearest).
"""

import argparse
import math
import multiprocessing
import os
import platform
import resource
import statistics
import time

import cv2
import numpy as np

from vlpa_planning import planner
from vlpa_planning.astar import GridSearch
from vlpa_planning.errors import PlanningCode
from vlpa_planning.grid import ObstacleGrid

CELL_PX = 5.0
METRES_PER_PX = (1.5, 1.47)
LAKE_SHARE = 0.12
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
    mask = np.zeros((size, size), np.uint8)
    cv2.fillPoly(mask, [np.round(p).astype(np.int32) for p in polygons], 1)
    return ObstacleGrid.from_obstacles(size, size, CELL_PX, masks=[mask.view(bool)],
                                       metres_per_px=METRES_PER_PX)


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


def _plan(size: int, n: int, seed: int, neighbours, budget_s: float) -> dict:
    rng = np.random.default_rng(seed)
    polygons = lakes(size, rng)
    t0 = time.perf_counter()
    grid = make_grid(size, polygons)
    t_grid = time.perf_counter() - t0
    home = next(p for p in ((size * 0.1 + d, size * 0.1 + d) for d in range(0, size, 7))
                if grid.is_free(*p))
    pts = targets(grid, home, n, rng)
    apart = GridSearch(grid)  # not the planner's, whose matrix cache would hide the cost
    t0 = time.perf_counter()
    planner.estimate_distances(apart, [home] + pts, neighbours=neighbours)
    t_dist = time.perf_counter() - t0
    settled = apart.cells_settled
    search = planner.search_for(grid)
    t0 = time.perf_counter()
    order = planner.order_targets(home, pts, grid, True, budget_s, neighbours=neighbours)
    t_order = time.perf_counter() - t0
    if order.code != PlanningCode.SUCCESS:
        raise RuntimeError(f'{size} px, {n} targets: {order.code.name} {order.message}')
    t0 = time.perf_counter()
    refined = planner.refine_route(home, [order.targets_px[i] for i in order.order], grid, True,
                                   target_ids=order.order)
    t_refine = time.perf_counter() - t0
    if refined.code != PlanningCode.SUCCESS:
        raise RuntimeError(f'{size} px, {n} targets: {refined.code.name} {refined.message}')
    blocked = sum(not search.line_clear(a, b) for leg in refined.legs
                  for a, b in zip(leg, leg[1:]))
    return dict(grid=t_grid, dist=t_dist, order=t_order, refine=t_refine,
                total=t_order + t_refine, length=refined.total_length,
                estimate=order.total_length, settled=settled, blocked=blocked,
                lake_share=float(grid.occupied.mean()),
                rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20)


def _child(conn, *args):
    try:
        conn.send(_plan(*args))
    except Exception as exc:  # noqa: BLE001 - reported by the parent as the run's result
        conn.send(f'{type(exc).__name__}: {exc}')
    conn.close()


def run_once(size: int, n: int, seed: int, neighbours, budget_s: float) -> dict:
    """One `_plan` in a forked process (its own peak RSS, in GiB, and no shared caches)."""
    ctx = multiprocessing.get_context('fork')
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, size, n, seed, neighbours, budget_s))
    proc.start()
    child.close()
    result = parent.recv()
    proc.join()
    if isinstance(result, str):
        raise RuntimeError(result)
    return result


def _row(size, n, kind, runs, ref):
    med = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
    gap = f'{100 * (med["length"] / ref - 1):+7.2f}' if ref else f'{"":>7}'
    return (f'{size:>5} {n:>5} {kind:>7} {med["grid"]:>6.2f} {med["dist"]:>7.2f} '
            f'{med["order"]:>7.2f} {med["refine"]:>7.2f} {med["total"]:>7.2f} '
            f'{med["rss"]:>6.2f} {med["length"] / 1000:>9.2f} {gap} '
            f'{med["settled"] / 1e6:>9.1f} {med["blocked"]:>4}')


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
    args = parser.parse_args(argv)
    print(f'machine: {platform.platform()}, {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cpus, python {platform.python_version()}')
    t0 = time.perf_counter()
    planner.warm_up()
    print(f'warm-up: {(time.perf_counter() - t0) * 1e3:.0f} ms; closed tours, '
          f'{CELL_PX:g} px cells, TSP budget {args.tsp_budget_s} s, sparse k = '
          f'{args.neighbours} (dense either way up to {planner.DENSE_MAX_WORK:.0e} points x '
          f'cells); times s, rss GiB (peak of the run\'s process), gap % against dense')
    print(f'{"px":>5} {"N":>5} {"kind":>7} {"grid":>6} {"dist":>7} {"order":>7} {"refine":>7} '
          f'{"total":>7} {"rss":>6} {"length_km":>9} {"gap%":>7} {"settled_M":>9} {"coll":>4}')
    for size, n, dense in QUICK if args.quick else FULL:
        ref = None
        kinds = [('sparse', args.neighbours)]
        if dense and not args.no_dense:
            kinds.insert(0, ('dense', None))
        for kind, neighbours in kinds:
            runs = [run_once(size, n, seed, neighbours, args.tsp_budget_s)
                    for seed in [size + n] * args.repeats]
            if kind == 'dense':
                ref = statistics.median(r['length'] for r in runs)
            print(_row(size, n, kind, runs, ref), flush=True)
        if not dense:
            cells = math.ceil(size / CELL_PX) ** 2
            print(f'{size:>5} {n:>5} {"dense":>7} skipped: one near-full-grid search per '
                  f'target, about {n * cells / 1e9:.1f} G cells')
    return 0
