"""`vlpa bench planning`: our planner on the nano30 inputs next to a paper-style baseline.

Per tile: targets = the paper's buildings, obstacles = lake points as 28 px discs (a disc holding
a target is left out, as the paper's code does), home at (10 %, 10 %), 5 px cells. Prints true
WGS-84 lengths open and closed, the papers' scoring, planning time, and the paper's figure;
checks every leg is collision-free and every target visited; writes DIR/<tile>.waypoints (open,
as the paper flew) and DIR/<tile>_closed.waypoints (with RTL). `--scale` adds the TSP / A*
scale study on synthetic maps; `--tsplib DIR` runs only the TSP against TSPLIB's proven optima
and the TSP libraries that are installed (fast-tsp, OR-Tools, elkai), in the same run.
"""

import argparse
import heapq
import math
import os
import platform
import random
import statistics
import time
from pathlib import Path

import numpy as np

from vlpa_planning import planner, tsp
from vlpa_planning.astar import GridSearch
from vlpa_planning.errors import PlanningCode
from vlpa_planning.geo import papers_projection_length_m, path_length_m
from vlpa_planning.grid import ObstacleGrid

from vlpa_bringup.bench import dataset
from vlpa_bringup.evaluation.paper_outputs import read_routes

LAKE_RADIUS_PX = 28.0
CELL_PX = 5.0
ALT_M = 100.0


def lake_discs(tile):
    """The tile's lakes as (x, y, LAKE_RADIUS_PX) discs, leaving out those that hold a target
    (as the paper's code does); returns (discs, 1-based numbers of the lakes left out)."""
    targets = tile.targets_px
    kept, left_out = [], []
    for k, (x, y) in enumerate(tile.lakes_px):
        if any(math.hypot(tx - x, ty - y) <= LAKE_RADIUS_PX for tx, ty in targets):
            left_out.append(k + 1)
        else:
            kept.append((x, y, LAKE_RADIUS_PX))
    return kept, left_out


def _to_latlon(tile, pts):
    return [tile.georef.pixel_to_latlon(x, y) for x, y in pts]


def _write_mission(path: Path, tile, route_px, closed: bool, home_alt: float):
    from vlpa_bridge.mission import (MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_WAYPOINT,
                                     MAV_FRAME_GLOBAL_RELATIVE_ALT, Mission, MissionItem)
    from vlpa_bridge.qgc_files import write_waypoints

    items = [MissionItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon, ALT_M)
             for lat, lon in _to_latlon(tile, route_px[1:-1] if closed else route_px[1:])]
    if closed:
        items.append(MissionItem(MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 0.0, 0.0, 0.0))
    write_waypoints(path, Mission(tile.home_latlon[0], tile.home_latlon[1], home_alt,
                                  tuple(items)))


def _check_route(grid, search, result, targets):
    collisions = sum(not search.line_clear(a, b) for leg in result.legs
                     for a, b in zip(leg, leg[1:]))
    visited = set(result.path)
    missed = sum(1 for t in result.targets_px if t not in visited)
    return collisions, missed + (len(targets) - len(result.targets_px))


# ---- paper-style baseline: plain 2-opt from a random order, pure-Python A* on 10 px cells ----

def _two_opt_open(points, rng):
    order = list(range(1, len(points)))
    rng.shuffle(order)
    route = [0] + order

    def d(a, b):
        return math.dist(points[a], points[b])

    improved = True
    while improved:
        improved = False
        for i in range(1, len(route) - 1):
            for j in range(i + 1, len(route)):
                a, b = route[i - 1], route[i]
                c = route[j]
                e = route[j + 1] if j + 1 < len(route) else None
                delta = d(a, c) - d(a, b)
                if e is not None:
                    delta += d(b, e) - d(c, e)
                if delta < -1e-9:
                    route[i:j + 1] = route[i:j + 1][::-1]
                    improved = True
    return route[1:]


def _python_astar(occ, start, goal):
    rows, cols = occ.shape
    if occ[start] or occ[goal]:
        return None
    g = {start: 0.0}
    parent = {start: None}
    heap = [(0.0, start)]
    closed = set()
    while heap:
        _, node = heapq.heappop(heap)
        if node in closed:
            continue
        if node == goal:
            path = []
            while node is not None:
                path.append(node)
                node = parent[node]
            return path[::-1]
        closed.add(node)
        r, c = node
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr or dc) and 0 <= nr < rows and 0 <= nc < cols and not occ[nr, nc]:
                    cand = g[node] + (math.sqrt(2) if dr and dc else 1.0)
                    if cand < g.get((nr, nc), math.inf):
                        g[(nr, nc)] = cand
                        parent[(nr, nc)] = node
                        h = math.hypot(nr - goal[0], nc - goal[1])
                        heapq.heappush(heap, (cand + h, (nr, nc)))
    return None


def _baseline(tile, discs, seed):
    rng = random.Random(seed)
    pts = [tile.home_px] + list(tile.targets_px)
    order = _two_opt_open(pts, rng)
    grid = ObstacleGrid.from_obstacles(tile.georef.width_px, tile.georef.height_px, 10.0,
                                       discs=discs)
    occ = grid.occupied
    route, dropped = [pts[0]], 0
    for k in order:
        a, b = route[-1], pts[k]
        cells = _python_astar(occ, grid.cell_of(*a), grid.cell_of(*b))
        if cells is None:
            dropped += 1
            continue
        route.extend(grid.cell_centre(r, c) for r, c in cells[1:-1])
        route.append(b)
    return route, dropped


# ---- the benchmark ----

def _timed(fn, repeats: int):
    """fn()'s last result and the median of `repeats` wall-clock timings, seconds."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, statistics.median(times)


def run_tiles(root: Path, out: Path, time_budget_s: float, repeats: int = 5):
    tiles = dataset.load_tiles(root)
    paper_km = dataset.paper_lengths_km(root)
    out.mkdir(parents=True, exist_ok=True)
    header = (f'{"tile":>4} {"N":>3} {"open_m":>8} {"closed_m":>8} {"paper_sc":>8} '
              f'{"ours_sc":>8} {"base_m":>8} {"t_ours_ms":>9} {"t_open_ms":>9} {"t_base_ms":>9} '
              f'{"coll":>4} {"miss":>4}  notes')
    print(header)
    tot = dict(open=0.0, closed=0.0, ours_sc=0.0, paper_sc=0.0, base=0.0, paper_true=0.0,
               t_ours=[], t_open=[], t_base=[], coll=0, miss=0, dropped=0)
    paper_paths = read_routes(root / 'paper_outputs' / 'tsp_astar' / 'Astar_coordinates.txt')
    for tile in tiles:
        discs, left_out = lake_discs(tile)
        notes = [f'lake(s) {left_out} hold a target: left out'] if left_out else []

        def ours(kinds=(False, True)):
            grid = ObstacleGrid.from_obstacles(
                tile.georef.width_px, tile.georef.height_px, CELL_PX, discs=discs,
                metres_per_px=tile.georef.metres_per_pixel())
            return grid, {c: planner.plan_route(tile.home_px, tile.targets_px, grid, c,
                                                time_budget_s=time_budget_s)
                          for c in kinds}

        (grid, routes), t_ours = _timed(ours, repeats)
        _, t_open = _timed(lambda: ours((False,)), repeats)
        search = planner.search_for(grid)
        lengths = {}
        for closed, r in routes.items():
            if r.code != PlanningCode.SUCCESS:
                notes.append(f'{"closed" if closed else "open"}: {r.code.name} {r.message}')
                continue
            coll, miss = _check_route(grid, search, r, tile.targets_px)
            tot['coll'] += coll
            tot['miss'] += miss
            lengths[closed] = path_length_m(_to_latlon(tile, r.path))
            notes.extend(w for w in r.warnings if w not in notes)
            name = f'{tile.index}_closed.waypoints' if closed else f'{tile.index}.waypoints'
            _write_mission(out / name, tile, r.path, closed, _home_alt(root, tile.index))
        ours_sc = papers_projection_length_m(_to_latlon(tile, routes[False].path))
        (base_route, dropped), t_base = _timed(lambda: _baseline(tile, discs, seed=tile.index),
                                               repeats)
        base_m = path_length_m(_to_latlon(tile, base_route))
        if dropped:
            notes.append(f'baseline dropped {dropped} leg(s)')
        tot['dropped'] += dropped
        tot['open'] += lengths.get(False, math.nan)
        tot['closed'] += lengths.get(True, math.nan)
        tot['ours_sc'] += ours_sc
        tot['paper_sc'] += paper_km.get(tile.index, math.nan) * 1000
        tot['base'] += base_m
        tot['paper_true'] += path_length_m(paper_paths.get(tile.index, []))
        tot['t_ours'].append(t_ours)
        tot['t_open'].append(t_open)
        tot['t_base'].append(t_base)
        print(f'{tile.index:>4} {len(tile.targets_latlon):>3} '
              f'{lengths.get(False, math.nan):>8.0f} {lengths.get(True, math.nan):>8.0f} '
              f'{paper_km.get(tile.index, math.nan) * 1000:>8.0f} {ours_sc:>8.0f} {base_m:>8.0f} '
              f'{t_ours * 1e3:>9.1f} {t_open * 1e3:>9.1f} {t_base * 1e3:>9.1f} {coll:>4} '
              f'{miss:>4}  '
              f'{"; ".join(notes)}')
    print()
    print(f'SUM 30 tiles, true WGS-84: open {tot["open"] / 1000:.2f} km (goal <= 41.4), '
          f'closed {tot["closed"] / 1000:.2f} km (goal <= 59.5); paper TSP+A* true open '
          f'{tot["paper_true"] / 1000:.2f} km')
    print(f'SUM papers\' scoring: ours open {tot["ours_sc"] / 1000:.2f} km, paper '
          f'{tot["paper_sc"] / 1000:.2f} km')
    print(f'baseline (seeded random-start 2-opt, open, pure-Python A* 10 px): '
          f'{tot["base"] / 1000:.2f} km true, {tot["dropped"]} legs dropped')
    t_o, t_op, t_b = sum(tot['t_ours']), sum(tot['t_open']), sum(tot['t_base'])
    print(f'planning time (each tile the median of {repeats} runs), 30 tiles: ours (grid + open '
          f'+ closed) {t_o * 1e3:.0f} ms total, median '
          f'{statistics.median(tot["t_ours"]) * 1e3:.1f} ms/tile; ours open only (the '
          f'baseline\'s task) {t_op * 1e3:.0f} ms; baseline (open only) {t_b * 1e3:.0f} ms '
          f'total, median {statistics.median(tot["t_base"]) * 1e3:.1f} ms/tile; baseline/ours '
          f'open only = {t_b / t_op:.1f}x')
    print(f'collisions {tot["coll"]}, targets missed {tot["miss"]}')
    return tot


def _home_alt(root: Path, index: int) -> float:
    try:
        return dataset.human_plan(root, index).home_alt_amsl
    except Exception:  # noqa: BLE001 - a missing or odd human plan only costs the home altitude
        return 0.0


def _targets(rng, n, size, clustered, free):
    if clustered:
        centres = rng.random((max(1, n // 25), 2)) * size
        pts = centres[rng.integers(len(centres), size=4 * n)] + rng.normal(0, size / 30,
                                                                           (4 * n, 2))
    else:
        pts = rng.random((4 * n, 2)) * size
    pts = pts[(pts >= 0).all(1) & (pts < size).all(1)]
    ok = [p for p in pts if free(p)]
    return ok[:n]


SCALE_SEEDS = 5


def _tsp_gaps(rng, n, clustered, budget_ms):
    """One instance: (ILS gap %, ILS ms, fast-tsp 0.1 s gap %, its ms, ILS capped); the
    reference is the best of fast-tsp 3 s (0.1 s for tiny N), the ILS and fast-tsp 0.1 s."""
    pts = np.array(_targets(rng, n + 1, 600.0, clustered, lambda p: True))
    d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    t0 = time.perf_counter()
    ils = tsp.solve(d, True, 'ils', time_budget_s=budget_ms / 1000)
    t_ils = time.perf_counter() - t0
    t0 = time.perf_counter()
    ft = tsp.solve(d, True, 'fast_tsp', time_budget_s=0.1)
    t_ft = time.perf_counter() - t0
    ref = min(tsp.solve(d, True, 'fast_tsp', time_budget_s=3.0 if n > 10 else 0.1).cost,
              ils.cost, ft.cost)
    return (100 * (ils.cost / ref - 1), t_ils * 1e3, 100 * (ft.cost / ref - 1), t_ft * 1e3,
            ils.capped)


def run_scale(budget_ms: float):
    print('\nSCALE: TSP gap vs reference (best of fast-tsp 3 s and ILS), closed tour, '
          f'Euclidean targets; N = 1000: medians over {SCALE_SEEDS} seeds (gaps per seed)')
    print(f'{"N":>5} {"kind":>9} {"ils_gap%":>8} {"ils_ms":>7} {"ft_gap%":>8} {"ft_ms":>6}')
    rng = np.random.default_rng(7)
    for n in (10, 100, 300, 1000):
        for clustered in (False, True):
            runs = [_tsp_gaps(rng, n, clustered, budget_ms)
                    for _ in range(SCALE_SEEDS if n == 1000 else 1)]
            med = [statistics.median(r[k] for r in runs) for k in range(4)]
            line = (f'{n:>5} {"cluster" if clustered else "random":>9} {med[0]:>8.2f} '
                    f'{med[1]:>7.0f} {med[2]:>8.2f} {med[3]:>6.0f}')
            if len(runs) > 1:
                line += '   ils gaps ' + ' '.join(f'{r[0]:.2f}' for r in runs)
            if any(r[4] for r in runs):
                line += f'   ILS capped in {sum(r[4] for r in runs)} run(s)'
            print(line)
    print('\nSCALE: grid stages, 20 % obstacles as discs, 1 px cells')
    print(f'{"grid":>9} {"N":>4} {"grid_ms":>7} {"matrix_ms":>9} {"tsp_ms":>6} '
          f'{"leg_med_ms":>10} {"cross_med_ms":>12} {"py_leg_med_ms":>13}')
    for size, n in ((600, 50), (2000, 50)):
        r = np.random.default_rng(size)
        discs = []
        occ_frac = 0.0
        while occ_frac < 0.2:
            discs.append((*(r.random(2) * size), r.uniform(size / 60, size / 20)))
            occ_frac = sum(math.pi * d[2] ** 2 for d in discs) / size ** 2 * 0.85
        t0 = time.perf_counter()
        grid = ObstacleGrid.from_obstacles(size, size, 1.0, discs=discs)
        t_grid = time.perf_counter() - t0
        search = GridSearch(grid)
        pts = _targets(r, n + 1, float(size), False, lambda p: grid.is_free(*p))
        t0 = time.perf_counter()
        d = planner.distance_matrix(search, pts)
        t_mat = time.perf_counter() - t0
        finite = np.isfinite(d[0])
        keep = [p for p, f in zip(pts, finite) if f]
        d = d[np.ix_(finite, finite)]
        t0 = time.perf_counter()
        order = tsp.solve(d, True).order
        t_tsp = time.perf_counter() - t0
        stops = [keep[0]] + [keep[i + 1] for i in order] + [keep[0]]
        legs, py_legs = [], []
        for a, b in zip(stops, stops[1:]):
            t0 = time.perf_counter()
            search.astar(a, b)
            legs.append(time.perf_counter() - t0)
        for a, b in list(zip(stops, stops[1:]))[:10]:
            t0 = time.perf_counter()
            _python_astar(grid.occupied, grid.cell_of(*a), grid.cell_of(*b))
            py_legs.append(time.perf_counter() - t0)
        cross = []
        for _ in range(10):
            corner = _targets(r, 1, size / 10, False, lambda p: grid.is_free(*p))
            far = _targets(r, 1, size / 10, False,
                           lambda p: grid.is_free(size - 1 - p[0], size - 1 - p[1]))
            if not corner or not far:
                continue
            goal = (size - 1 - far[0][0], size - 1 - far[0][1])
            t0 = time.perf_counter()
            search.astar(corner[0], goal)
            cross.append(time.perf_counter() - t0)
        print(f'{size:>4}x{size:<4} {len(keep) - 1:>4} {t_grid * 1e3:>7.0f} {t_mat * 1e3:>9.0f} '
              f'{t_tsp * 1e3:>6.1f} {statistics.median(legs) * 1e3:>10.3f} '
              f'{statistics.median(cross) * 1e3:>12.2f} {statistics.median(py_legs) * 1e3:>13.2f}')


# ---- TSPLIB: the TSP solver against proven optima and the libraries, same run ----

def _lib_fast_tsp(d, budget_s):
    return list(tsp.solve(d, True, 'fast_tsp', time_budget_s=budget_s).order)


def _lib_ortools(d, budget_s):
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(d)
    rows = d.astype(int).tolist()
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitCallback(
        lambda i, j: rows[manager.IndexToNode(i)][manager.IndexToNode(j)])
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(max(1, int(budget_s * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    index, tour = routing.Start(0), []
    while not routing.IsEnd(index):
        tour.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return [k - 1 for k in tour[1:]]


def _lib_elkai(d, budget_s):
    """LKH-3 searching for the budget (TIME_LIMIT) after a short subgradient ascent
    (INITIAL_PERIOD 20 instead of N / 2, so that the search gets most of a short budget), seed
    1. elkai's public call sets only RUNS, so its LKH parameter string goes in directly (elkai
    2.0.1)."""
    from elkai import _elkai

    n = len(d)
    rows = '\n'.join(' '.join(map(str, row)) for row in d.astype(int).tolist())
    problem = (f'TYPE : TSP\nDIMENSION : {n}\nEDGE_WEIGHT_TYPE : EXPLICIT\n'
               f'EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n{rows}\n')
    params = (f'PROBLEM_FILE = :stdin:\nRUNS = 1\nSEED = 1\nINITIAL_PERIOD = 20\n'
              f'TIME_LIMIT = {budget_s}\nTRACE_LEVEL = 0\n')
    tour = [v - 1 for v in _elkai.solve_problem(params, problem)]
    k = tour.index(0)
    return [v - 1 for v in tour[k + 1:] + tour[:k]]


# module name, solver of (matrix, budget in s)
TSPLIB_LIBRARIES = (('fast_tsp', _lib_fast_tsp), ('ortools', _lib_ortools),
                    ('elkai', _lib_elkai))


def run_tsplib(root: Path, budgets, libraries, seeds: int = 1):
    """Closed tours of the TSPLIB instances in root (*.tsp with optima.txt): per instance N,
    optimum, our gap and time at each budget (with seeds > 1 the mean gap over kick seeds 0..
    seeds-1 and the median time; whether a second run of seed 0 gave the same tour and whether
    the wall-clock cap cut in), then each importable library's gap and time in the same run
    ("none": no tour within the budget, counted as an infinite gap); medians and worst at the
    end."""
    import importlib.util

    from vlpa_planning import tsplib

    optima = tsplib.read_optima(root / 'optima.txt')
    names = sorted((p.stem for p in root.glob('*.tsp') if p.stem in optima),
                   key=lambda name: (len(tsplib.read(root / f'{name}.tsp').coords), name))
    libs = [lib for lib in TSPLIB_LIBRARIES if lib[0] in libraries]
    missing = [name for name, _ in libs if importlib.util.find_spec(name) is None]
    if missing:
        print(f'not installed, left out: {", ".join(missing)}')
    libs = [lib for lib in libs if lib[0] not in missing]
    columns = []
    for b in budgets:
        columns.append((f'ours@{b:g}s', 'ils', b))
        columns += [(f'{name}@{b:g}s', fn, b) for name, fn in libs]
    mean = f', the mean over kick seeds 0-{seeds - 1}' if seeds > 1 else ''
    print(f'TSPLIB closed tours, gap % over the proven optimum and wall time ms; ours: '
          f'tsp.solve(method="ils"){mean}, "same" = a second run gave the same tour, "cap" = '
          f'the wall clock ({tsp.CAP_FACTOR:g} x budget) cut in; load '
          f'{os.getloadavg()[0]:.1f}')
    print(f'{"name":>8} {"N":>5} {"optimum":>8} ' + ' '.join(f'{c[0]:>18}' for c in columns))
    gaps = {c[0]: [] for c in columns}
    for name in names:
        d = tsplib.read(root / f'{name}.tsp').distances()
        cells = []
        for label, fn, budget in columns:
            if fn == 'ils':
                # seed 0 twice (the same tour?), then the other seeds
                runs, times = [], []
                for seed in (0, 0, *range(1, seeds)):
                    t0 = time.perf_counter()
                    runs.append(tsp.solve(d, True, 'ils', time_budget_s=budget, seed=seed))
                    times.append(time.perf_counter() - t0)
                again = runs.pop(1)
                del times[1]
                elapsed = statistics.median(times)
                order = runs[0].order
                note = (' same' if again.order == order else ' DIFF') + (
                    ' cap' if again.capped or any(r.capped for r in runs) else '')
            else:
                t0 = time.perf_counter()
                order = fn(d, budget)
                elapsed = time.perf_counter() - t0
                runs, note = None, ''
            if order is None:
                gaps[label].append(math.inf)
                cells.append(f'{"none":>6} {elapsed * 1e3:6.0f}{note:<5}')
                continue
            if sorted(order) != list(range(len(d) - 1)):
                raise RuntimeError(f'{label} returned no tour of {name}')
            cost = (statistics.mean(r.cost for r in runs) if runs
                    else tsp.route_cost(d, order, True))
            gap = 100 * (cost / optima[name] - 1)
            gaps[label].append(gap)
            cells.append(f'{gap:6.2f} {elapsed * 1e3:6.0f}{note:<5}')
        print(f'{name:>8} {len(d):>5} {optima[name]:>8.0f} ' + ' '.join(f'{c:>18}'
                                                                        for c in cells),
              flush=True)
    print(f'{"median":>23} ' + ' '.join(f'{statistics.median(gaps[c[0]]):>11.3f}{"":7}'
                                        for c in columns))
    print(f'{"worst":>23} ' + ' '.join(f'{max(gaps[c[0]]):>11.3f}{"":7}' for c in columns))
    return gaps


def main(argv=None):
    parser = argparse.ArgumentParser(prog='vlpa bench planning',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, default=dataset.DEFAULT_ROOT,
                        help='nano30 folder (default: ../shared/benchmark/nano30)')
    parser.add_argument('--out', type=Path, default=Path('out/bench_planning'),
                        help='folder for the <tile>.waypoints files')
    parser.add_argument('--tsp-budget-ms', type=float, default=300.0,
                        help='TSP time cap per call (ms)')
    parser.add_argument('--repeats', type=int, default=5,
                        help='timing runs per tile (the median is printed)')
    parser.add_argument('--scale', action='store_true', help='also run the scale study')
    parser.add_argument('--scale-only', action='store_true',
                        help='run only the scale study (no tile benchmark)')
    parser.add_argument('--tsplib', type=Path, metavar='DIR',
                        help='run only the TSPLIB study on DIR/*.tsp and DIR/optima.txt '
                             '(e.g. ../shared/benchmark/tsplib)')
    parser.add_argument('--tsplib-budgets', default='0.3,1',
                        help='TSP budgets (s) for the TSPLIB study, comma-separated')
    parser.add_argument('--tsplib-seeds', type=int, default=1, metavar='K',
                        help='with --tsplib: our gap as the mean over kick seeds 0..K-1 (each '
                             'reproducible), which one lucky or unlucky seed cannot decide')
    parser.add_argument('--tsplib-libraries', default='fast_tsp,ortools',
                        help='libraries measured beside ours where installed: fast_tsp, '
                             'ortools, elkai (LKH-3 for the budget, after its ascent: '
                             'non-commercial licence, so not a dependency)')
    args = parser.parse_args(argv)
    print(f'machine: {platform.platform()}, {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cpus, python {platform.python_version()}')
    t0 = time.perf_counter()
    planner.warm_up()
    print(f'warm-up (planner.warm_up: load or compile the numba kernels): '
          f'{(time.perf_counter() - t0) * 1e3:.0f} ms')
    if args.tsplib:
        run_tsplib(args.tsplib, [float(b) for b in args.tsplib_budgets.split(',')],
                   args.tsplib_libraries.split(','), args.tsplib_seeds)
    elif args.scale_only:
        pass
    elif not (args.data / 'georef.csv').is_file():
        print(f'nano30 data not found at {args.data}: skipping the tile benchmark')
    else:
        run_tiles(args.data, args.out, args.tsp_budget_ms / 1000, args.repeats)
    if args.scale or args.scale_only:
        run_scale(args.tsp_budget_ms)
    return 0
