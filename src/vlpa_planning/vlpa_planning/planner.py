"""The planning API the ROS nodes call: order targets (TSP), refine legs (A*), single legs,
re-plan a mission in flight from the vehicle (`replan_route`).

All points are image pixels (x right, y down) on the grid's tile; lengths are ground units of
the grid (metres when its `metres_per_px` comes from the geo-reference). Every function returns
a result with a `PlanningCode` and a message instead of raising on planning failures; malformed
arguments (wrong shapes, unknown method) raise `PlanningError(INVALID_INPUT)`.

A target inside an obstacle is moved to the centre of the nearest free cell when one lies within
`goal_tolerance` (default: two cell diagonals) and a warning says so; otherwise GOAL_OCCUPIED.
Nothing is dropped: an unreachable target fails the call with NO_VALID_PATH naming it.
"""

import math
import threading
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy.sparse import csgraph, csr_matrix

from vlpa_planning import sorties, tsp
from vlpa_planning.astar import GridSearch
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.grid import ObstacleGrid

Point = tuple[float, float]

DENSE_MAX_WORK = 1_000_000  # points x grid cells up to which distances are exact for all pairs
NEIGHBOURS = 12  # beyond it, exact distances to each point's nearest; straight lengths elsewhere
REORDER_RISE = 0.005  # re-order once when flown legs make the tour longer than this fraction
SPLIT_ROUNDS = 2  # the split on the estimate, and one on chained upper bounds if needed

_last_search = threading.local()  # .search: the GridSearch of this thread's last grid


@dataclass(frozen=True)
class OrderResult:
    """order: indices into the input targets, in visiting order (empty on failure).
    targets_px: the targets as planned (relocated ones moved), in input order.
    leg_lengths: estimated collision-free leg lengths along the order, home first, the return
    leg last when closed; total_length their sum. method: TSP solver used; optimal: proven.
    sortie_starts: where each flight begins in `order` ((0,): one flight); with several, the
    leg lengths go sortie by sortie, each from home back to home."""

    code: PlanningCode
    message: str
    order: tuple[int, ...] = ()
    targets_px: tuple[Point, ...] = ()
    leg_lengths: tuple[float, ...] = ()
    total_length: float = 0.0
    warnings: tuple[str, ...] = ()
    method: str = ''
    optimal: bool = False
    sortie_starts: tuple[int, ...] = ()


@dataclass(frozen=True)
class RefineResult:
    """legs: one pixel polyline per leg (home -> t1, t1 -> t2, ..., [tN -> home]), each from its
    start to its end point; path: all legs joined (shared ends once), home first.
    sortie_starts, sortie_lengths: see refine_sorties ((0,) and () from refine_route)."""

    code: PlanningCode
    message: str
    legs: tuple[tuple[Point, ...], ...] = ()
    path: tuple[Point, ...] = ()
    leg_lengths: tuple[float, ...] = ()
    total_length: float = 0.0
    targets_px: tuple[Point, ...] = ()
    warnings: tuple[str, ...] = ()
    sortie_starts: tuple[int, ...] = ()
    sortie_lengths: tuple[float, ...] = ()


@dataclass(frozen=True)
class LegResult:
    code: PlanningCode
    message: str
    points: tuple[Point, ...] = ()
    length: float = 0.0
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class RouteResult:
    """plan_route's answer: the ordering and the refined legs together."""

    code: PlanningCode
    message: str
    order: tuple[int, ...] = ()
    legs: tuple[tuple[Point, ...], ...] = ()
    path: tuple[Point, ...] = ()
    leg_lengths: tuple[float, ...] = ()
    total_length: float = 0.0
    targets_px: tuple[Point, ...] = ()
    warnings: tuple[str, ...] = ()
    method: str = ''
    optimal: bool = False


def search_for(grid: ObstacleGrid) -> GridSearch:
    """The `GridSearch` of this grid for the calling thread.

    Each thread keeps the search of the last grid it asked for, reused while it asks for that
    grid again (one mission's ordering and legs, `plan_path` on the latest grid), and replaced
    by the next grid's, so a thread holds at most one search and its workspaces (~0.4 MB on a
    512 px tile at 5 px cells). A cache keyed weakly on the grid cannot be used: the search
    references its grid, so no entry would ever go (every mission's grid and workspaces stay).
    """
    search = getattr(_last_search, 'search', None)
    if search is None or search.grid is not grid:
        search = _last_search.search = GridSearch(grid)
    return search


def _point(p, what: str) -> Point:
    try:
        x, y = float(p[0]), float(p[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'{what}: not an (x, y) point') from exc
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlanningError(PlanningCode.INVALID_INPUT, f'{what}: non-finite coordinates')
    return x, y


class _Failure(Exception):
    def __init__(self, code: PlanningCode, message: str, targets_px=()):
        super().__init__(message)
        self.code = code
        self.message = message
        self.targets_px = tuple(targets_px)


def _default_tolerance(grid: ObstacleGrid, tolerance: Optional[float]) -> float:
    return 2.0 * grid.step_lengths()[2] if tolerance is None else float(tolerance)


def _target_ids(count: int, ids: Optional[Sequence[int]]) -> list[int]:
    """How messages number `count` targets: `ids`, or their places 0..count-1."""
    ids = list(range(count)) if ids is None else [int(i) for i in ids]
    if len(ids) != count:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'{len(ids)} target ids for {count} '
                            'targets')
    return ids


def _prepare(home, targets, grid: ObstacleGrid, tolerance: Optional[float],
             warnings: list, start_name: str = 'home', target_name: str = 'target',
             ids: Optional[Sequence[int]] = None):
    """Validated home and targets (occupied targets relocated); raises _Failure. Messages
    number target i as ids[i] (default i)."""
    ids = _target_ids(len(targets), ids)
    home = _point(home, start_name)
    pts = [_point(t, f'{target_name} {ids[i]}') for i, t in enumerate(targets)]
    if not grid.in_map(*home):
        raise _Failure(PlanningCode.OUTSIDE_MAP, f'{start_name} {home} is outside the '
                       f'{grid.width_px}x{grid.height_px} px map')
    outside = [ids[i] for i, p in enumerate(pts) if not grid.in_map(*p)]
    if outside:
        raise _Failure(PlanningCode.OUTSIDE_MAP, f'{target_name}(s) {outside} outside the '
                       f'{grid.width_px}x{grid.height_px} px map')
    if not grid.is_free(*home):
        raise _Failure(PlanningCode.START_OCCUPIED, f'{start_name} {home} is inside an obstacle')
    tol = _default_tolerance(grid, tolerance)
    blocked = []
    for i, p in enumerate(pts):
        if grid.is_free(*p):
            continue
        moved = grid.nearest_free(p[0], p[1], tol)
        if moved is None:
            blocked.append(ids[i])
            continue
        warnings.append(f'{target_name} {ids[i]} at ({p[0]:.1f}, {p[1]:.1f}) px is inside an '
                        f'obstacle: moved {grid.ground_distance(p, moved):.2f} to '
                        f'({moved[0]:.1f}, {moved[1]:.1f}) px')
        pts[i] = moved
    if blocked:
        raise _Failure(PlanningCode.GOAL_OCCUPIED, f'{target_name}(s) {blocked} inside obstacles '
                       f'with no free cell within {tol:.2f}')
    return home, pts


def distance_matrix(search: GridSearch, points: Sequence[Point], smooth: bool = True):
    """Symmetric matrix of collision-free path lengths between points (inf when unreachable):
    straight where the segment is clear, else the shortened shortest grid path (read-only;
    see `GridSearch.distance_matrix`). One grid search per point; ordering many points uses
    `estimate_distances`."""
    return search.distance_matrix(points, smooth)


def estimate_distances(search: GridSearch, points: Sequence[Point], smooth: bool = True,
                       neighbours: Optional[int] = NEIGHBOURS):
    """(matrix, exact) for ordering: `distance_matrix` (exact everywhere) when `neighbours` is
    None or the points times the grid's cells are at most DENSE_MAX_WORK (its cost, well
    under a second); else the path lengths between each point and its `neighbours` nearest
    (`GridSearch.neighbour_distances`) where `exact`, elsewhere the straight length, a lower
    bound (inf between unconnected free regions). Points must lie on free cells."""
    if neighbours is None or len(points) * search.grid.occupied.size <= DENSE_MAX_WORK:
        dist = distance_matrix(search, points, smooth).copy()  # the caller's to correct
        return dist, np.ones(dist.shape, bool)
    pts = np.asarray(points, np.float64)
    ground = pts * np.asarray(search.grid.metres_per_px)
    dist = np.sqrt(((ground[:, None, :] - ground[None, :, :]) ** 2).sum(-1))
    comp = search.components_of(pts)
    dist[comp[:, None] != comp[None, :]] = np.inf
    pairs, lengths = search.neighbour_distances(pts, neighbours, smooth)
    a, b = pairs.T
    exact = np.eye(len(pts), dtype=bool)
    dist[a, b] = dist[b, a] = lengths
    exact[a, b] = exact[b, a] = True
    return dist, exact


def sortie_distances(search: GridSearch, points: Sequence[Point], smooth: bool = True,
                     neighbours: Optional[int] = NEIGHBOURS):
    """(matrix, exact) for splitting into sorties: `estimate_distances`, with the lengths from
    the first point (home) to every other searched (one grid search): every flight's first
    and last legs."""
    dist, exact = estimate_distances(search, points, smooth, neighbours)
    if not exact.all():
        dist[0, 1:] = dist[1:, 0] = search.distances_from(points[0], points[1:], smooth)
        exact[0, :] = exact[:, 0] = True
    return dist, exact


def chained(dist, exact) -> np.ndarray:
    """`dist` where `exact`, elsewhere the shortest chain of exact lengths (through near
    neighbours and, after `sortie_distances`, home): an upper bound on the path, but for the
    searches' own shortening error, where the estimate holds a lower bound."""
    known = np.where(exact & np.isfinite(dist), dist, 0.0)
    chains = csgraph.dijkstra(csr_matrix(known), directed=False)
    return np.where(exact, dist, chains)


def _route_nodes(order, closed: bool) -> list[int]:
    return [0] + [i + 1 for i in order] + ([0] if closed else [])


def _correct_legs(search: GridSearch, points, dist, exact, nodes, smooth: bool,
                  flown: set) -> float:
    """Replaces the lengths of the route's legs not yet in `flown` (pairs a < b) by those of
    the paths refinement flies (`GridSearch.astar`, one length either way), lower bounds and
    the distance searches' own path lengths alike, and adds them to `flown`; returns how much
    longer the route became."""
    rise = 0.0
    for a, b in zip(nodes, nodes[1:]):
        if (min(a, b), max(a, b)) not in flown:
            leg = search.astar(points[a], points[b], smooth)
            length = math.inf if leg is None else leg.length
            rise += length - dist[a, b]
            dist[a, b] = dist[b, a] = length
            exact[a, b] = exact[b, a] = True
            flown.add((min(a, b), max(a, b)))
    return rise


def order_targets(home_px, targets_px, grid: ObstacleGrid, closed: bool,
                  time_budget_s: float = 0.3, goal_tolerance: Optional[float] = None,
                  method: str = 'auto', smooth: bool = True,
                  neighbours: Optional[int] = NEIGHBOURS) -> OrderResult:
    """Visiting order of the targets from home (closed: back to home) on obstacle-aware lengths.

    method: see `tsp.solve` ('auto' is exact up to tsp.EXACT_MAX_TARGETS targets, then the
    reproducible ILS); time_budget_s caps each heuristic search. The lengths are
    `estimate_distances` with `neighbours` (None: exact between all pairs, one grid search per
    point). The order's legs are then measured as refinement flies them (lower bounds and
    search lengths alike), and when that makes the route more than REORDER_RISE longer it is
    ordered once more on the corrected lengths. The leg lengths returned are those flown.
    """
    warnings: list = []
    try:
        search, stops, dist, exact = _ordering_distances(home_px, targets_px, grid,
                                                         goal_tolerance, smooth, neighbours,
                                                         warnings)
    except _Failure as f:
        return OrderResult(f.code, f.message, targets_px=f.targets_px, warnings=tuple(warnings))
    pts = stops[1:]
    result = tsp.solve(dist, closed, method, time_budget_s)
    capped = result.capped
    flown: set = set()
    rise = _correct_legs(search, stops, dist, exact, _route_nodes(result.order, closed), smooth,
                         flown)
    if rise > REORDER_RISE * result.cost:
        result = tsp.solve(dist, closed, method, time_budget_s)
        capped |= result.capped
        _correct_legs(search, stops, dist, exact, _route_nodes(result.order, closed), smooth,
                      flown)
    if capped:
        warnings.append(f'TSP search cut by its wall-clock cap ({tsp.CAP_FACTOR:g} x the '
                        f'{time_budget_s} s budget) before its counted work ended; the order may '
                        'vary with machine load')
    nodes = _route_nodes(result.order, closed)
    legs = tuple(float(dist[a, b]) for a, b in zip(nodes, nodes[1:]))
    return OrderResult(PlanningCode.SUCCESS,
                       f'{len(pts)} targets ordered ({result.method}, '
                       f'{"closed" if closed else "open"}), est. length {sum(legs):.1f}',
                       result.order, tuple(pts), legs, float(sum(legs)), tuple(warnings),
                       result.method, result.optimal, (0,))


def _ordering_distances(home_px, targets_px, grid, goal_tolerance, smooth, neighbours,
                        warnings, distances=estimate_distances):
    """(search, [home] + targets as planned, dist, exact) for ordering, by `distances`; raises
    _Failure (no targets, bad points, a target no path from home reaches)."""
    if len(targets_px) == 0:
        raise _Failure(PlanningCode.NO_VIAPOINTS_GIVEN, 'no targets to visit')
    home, pts = _prepare(home_px, targets_px, grid, goal_tolerance, warnings)
    search = search_for(grid)
    stops = [home] + pts
    dist, exact = distances(search, stops, smooth, neighbours)
    unreachable = [i for i in range(len(pts)) if not math.isfinite(dist[0, i + 1])]
    if unreachable:
        raise _Failure(PlanningCode.NO_VALID_PATH,
                       f'no collision-free path from home to target(s) {unreachable}', pts)
    return search, stops, dist, exact


def _starts(parts) -> tuple[int, ...]:
    """Where each of these consecutive parts begins in their concatenation."""
    return tuple(int(v) for v in np.cumsum([0] + [len(p) for p in parts[:-1]]))


def order_sorties(home_px, targets_px, grid: ObstacleGrid, limit: float, visit_lengths=None,
                  time_budget_s: float = 0.3, goal_tolerance: Optional[float] = None,
                  method: str = 'auto', smooth: bool = True,
                  neighbours: Optional[int] = NEIGHBOURS,
                  routing_budget_s: float = sorties.ROUTING_BUDGET_S) -> OrderResult:
    """The targets in closed flights from home, each at most `limit` long: its legs (path
    lengths as `sortie_distances` estimates them) plus its targets' `visit_lengths` (e.g.
    `sorties.orbit_length`; default 0), by `sorties.plan_sorties`. Estimated legs of its plan
    and of its alternative are replaced by path lengths, a flight over the limit on them is cut
    in its order, and the shorter plan is kept; when its plan had to be cut, the targets are
    split again on upper bounds where legs are unsearched (`chained`: tight flights then keep
    the limit as searched, where PyVRP packs them over it on lower bounds), and the shortest
    plan is kept. A target whose own round trip exceeds the limit is NO_VALID_PATH naming it
    and its lengths."""
    warnings: list = []
    try:
        search, stops, dist, exact = _ordering_distances(home_px, targets_px, grid,
                                                         goal_tolerance, smooth, neighbours,
                                                         warnings, sortie_distances)
    except _Failure as f:
        return OrderResult(f.code, f.message, targets_px=f.targets_px, warnings=tuple(warnings))
    pts = tuple(stops[1:])
    visit = np.zeros(len(pts)) if visit_lengths is None else \
        np.asarray(visit_lengths, np.float64)
    best = None  # (total, flights): the shortest plan, its legs searched
    flown: set = set()
    capped = False  # a round cut by the wall clock may change which plan is shortest
    for split in range(SPLIT_ROUNDS):
        # again after a plan that had to be cut: on upper bounds where legs are unsearched
        planned = dist if split == 0 else chained(dist, exact)
        plan = sorties.plan_sorties(planned, limit, visit, time_budget_s, method,
                                    routing_budget_s)
        if plan.code != PlanningCode.SUCCESS:
            return OrderResult(plan.code, plan.message, targets_px=pts,
                               warnings=tuple(warnings))
        capped |= plan.capped
        over = False
        for parts in (plan.sorties, plan.alternative):
            for part in parts:
                _correct_legs(search, stops, dist, exact, _route_nodes(part, True), smooth,
                              flown)
            # a flight over the limit on its searched legs (PyVRP packs them tight on lower
            # bounds) is cut in its order, on those legs and home's (all searched)
            kept = []
            for part in parts:
                if sorties.sortie_length(dist, visit, part) <= limit:
                    kept.append(list(part))
                else:
                    kept.extend(sorties.split_tour(dist, visit, part, limit))
                    over |= parts is plan.sorties
            total = sum(sorties.sortie_length(dist, visit, p) for p in kept)
            if kept and (best is None or total < best[0]):
                best = (total, kept)
        if not over:
            break
    total, parts = best
    if capped:
        warnings.append(f'sortie search cut by its wall-clock cap ({tsp.CAP_FACTOR:g} x its '
                        'budget) before its counted work ended; the sorties may vary with '
                        'machine load')
    order = tuple(t for part in parts for t in part)
    legs = tuple(float(dist[a, b]) for part in parts
                 for a, b in zip(_route_nodes(part, True), _route_nodes(part, True)[1:]))
    return OrderResult(PlanningCode.SUCCESS,
                       f'{len(pts)} targets in {len(parts)} sortie(s) of at most {limit:.1f}, '
                       f'total {total:.1f}', order, pts, legs, float(sum(legs)),
                       tuple(warnings), 'sorties', False, _starts(parts))


def plan_leg(grid: ObstacleGrid, start_px, goal_px, smooth: bool = True,
             goal_tolerance: Optional[float] = None) -> LegResult:
    """One collision-free leg (for nav_msgs/GetPlan): straight when clear, else A* (+shortening).
    The goal is relocated like a target; the start must be free."""
    warnings: list = []
    try:
        start, (goal,) = _prepare(start_px, [goal_px], grid, goal_tolerance, warnings,
                                  'start', 'goal')
    except _Failure as f:
        return LegResult(f.code, f.message, warnings=tuple(warnings))
    path = search_for(grid).astar(start, goal, smooth)
    if path is None:
        return LegResult(PlanningCode.NO_VALID_PATH,
                         f'no collision-free path from {start} to {goal}',
                         warnings=tuple(warnings))
    return LegResult(PlanningCode.SUCCESS, f'{len(path.points)} points, length {path.length:.1f}',
                     path.points, path.length, tuple(warnings))


def refine_route(home_px, ordered_targets_px, grid: ObstacleGrid, closed: bool,
                 smooth: bool = True, goal_tolerance: Optional[float] = None,
                 target_ids: Optional[Sequence[int]] = None) -> RefineResult:
    """Collision-free polylines for home -> targets in the given order [-> home].

    Messages number the targets by `target_ids` (default: their place in the given order);
    give the visiting order to name them as the caller's list does."""
    warnings: list = []
    if len(ordered_targets_px) == 0:
        return RefineResult(PlanningCode.NO_VIAPOINTS_GIVEN, 'no targets to visit')
    ids = _target_ids(len(ordered_targets_px), target_ids)
    try:
        home, pts = _prepare(home_px, ordered_targets_px, grid, goal_tolerance, warnings,
                             ids=ids)
    except _Failure as f:
        return RefineResult(f.code, f.message, warnings=tuple(warnings))
    search = search_for(grid)
    stops = [home] + pts + ([home] if closed else [])
    legs, unreachable = [], []
    for k, (a, b) in enumerate(zip(stops, stops[1:])):
        leg = search.astar(a, b, smooth)
        if leg is None:
            unreachable.append(f'target {ids[k]}' if k < len(pts) else 'home (the return leg)')
        else:
            legs.append(leg)
    if unreachable:
        return RefineResult(PlanningCode.NO_VALID_PATH,
                            f'no collision-free path to {", ".join(unreachable)}',
                            targets_px=tuple(pts), warnings=tuple(warnings))
    path = list(legs[0].points)
    for leg in legs[1:]:
        path.extend(leg.points[1:])
    lengths = tuple(leg.length for leg in legs)
    return RefineResult(PlanningCode.SUCCESS,
                        f'{len(legs)} legs, {len(path)} points, length {sum(lengths):.1f}',
                        tuple(leg.points for leg in legs), tuple(path), lengths,
                        float(sum(lengths)), tuple(pts), tuple(warnings), (0,))


def refine_sorties(home_px, ordered_targets_px, sortie_starts: Sequence[int],
                   grid: ObstacleGrid, limit: float, visit_lengths=None, leg_length=None,
                   smooth: bool = True, goal_tolerance: Optional[float] = None,
                   target_ids: Optional[Sequence[int]] = None) -> RefineResult:
    """Collision-free polylines for closed flights from home: the targets (in visiting order)
    from sortie_starts[k] on form flight k.

    A flight's length is its legs, each measured by `leg_length` (a pixel polyline's length;
    default: the grid's ground length), plus its targets' `visit_lengths` (visiting order;
    default 0). A flight over `limit` is cut further, keeping its order (Prins' split on its
    flown legs, with the legs from and to home of its targets planned): refinement never
    re-orders, it may only add flights, and says so in a warning. A target whose own flown round
    trip exceeds the limit is NO_VALID_PATH naming it and its lengths. Numbering of targets in
    messages as refine_route."""
    warnings: list = []
    count = len(ordered_targets_px)
    if count == 0:
        return RefineResult(PlanningCode.NO_VIAPOINTS_GIVEN, 'no targets to visit')
    ids = _target_ids(count, target_ids)
    if not (math.isfinite(limit) and limit > 0):
        raise PlanningError(PlanningCode.INVALID_INPUT, f'flight limit {limit} is not positive')
    starts = [int(s) for s in sortie_starts]
    if not starts or starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])) \
            or starts[-1] >= count:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'sortie starts {starts} do not cut '
                            f'{count} targets into non-empty flights from the first')
    visit = np.zeros(count) if visit_lengths is None else np.asarray(visit_lengths, np.float64)
    if visit.shape != (count,):
        raise PlanningError(PlanningCode.INVALID_INPUT, f'{len(visit)} visit lengths for '
                            f'{count} targets')
    try:
        home, pts = _prepare(home_px, ordered_targets_px, grid, goal_tolerance, warnings,
                             ids=ids)
    except _Failure as f:
        return RefineResult(f.code, f.message, warnings=tuple(warnings))
    search = search_for(grid)
    stops = pts + [home]  # index -1: home
    legs: dict = {}

    def leg(a: int, b: int):
        """(points, length) of the leg from stop a to stop b; None when there is no path."""
        if (a, b) not in legs:
            path = search.astar(stops[a], stops[b], smooth)
            legs[a, b] = None if path is None else \
                (path.points, path.length if leg_length is None else float(leg_length(
                    path.points)))
        return legs[a, b]

    cuts, unreachable, far = [], [], []
    for k, (first, end) in enumerate(zip(starts, starts[1:] + [count])):
        nodes = [-1] + list(range(first, end)) + [-1]
        flown = [leg(a, b) for a, b in zip(nodes, nodes[1:])]
        missing = [nodes[i + 1] for i, f in enumerate(flown) if f is None]
        if missing:
            unreachable.extend(f'target {ids[t]}' if t >= 0 else 'home (the return leg)'
                               for t in missing)
            continue
        length = sum(f[1] for f in flown) + visit[first:end].sum()
        if length <= limit:
            cuts.append(first)
            continue
        alone = {t: (leg(-1, t), leg(t, -1)) for t in range(first, end)}
        lost = [t for t, (there, back) in alone.items() if there is None or back is None]
        if lost:
            unreachable.extend(f'target {ids[t]}' for t in lost)
            continue
        trips = {t: there[1] + visit[t] + back[1] for t, (there, back) in alone.items()}
        far.extend(f'target {ids[t]} ({trips[t]:.1f}: {alone[t][0][1]:.1f} from home)'
                   for t in trips if trips[t] > limit)
        if any(trips[t] > limit for t in trips):
            continue
        size = end - first
        dist = np.zeros((size + 1, size + 1))
        for j, t in enumerate(range(first, end), start=1):
            dist[0, j], dist[j, 0] = alone[t][0][1], alone[t][1][1]
            if t + 1 < end:
                dist[j, j + 1] = legs[t, t + 1][1]
        parts = sorties.split_tour(dist, visit[first:end], list(range(size)), limit)
        cuts.extend(first + p[0] for p in parts)
        warnings.append(f'flight {k + 1} is {length:.1f} long as flown, over the limit of '
                        f'{limit:.1f}: cut into {len(parts)} flights')
    if unreachable:
        return RefineResult(PlanningCode.NO_VALID_PATH,
                            f'no collision-free path to {", ".join(unreachable)}',
                            targets_px=tuple(pts), warnings=tuple(warnings))
    if far:
        return RefineResult(PlanningCode.NO_VALID_PATH,
                            f'no flight of at most {limit:.1f} reaches and returns from '
                            f'{", ".join(far)} as flown', targets_px=tuple(pts),
                            warnings=tuple(warnings))
    flown, sortie_lengths = [], []
    for first, end in zip(cuts, cuts[1:] + [count]):
        nodes = [-1] + list(range(first, end)) + [-1]
        flight = [leg(a, b) for a, b in zip(nodes, nodes[1:])]
        flown.extend(flight)
        sortie_lengths.append(float(sum(f[1] for f in flight) + visit[first:end].sum()))
    path = list(flown[0][0])
    for points, _ in flown[1:]:
        path.extend(points[1:])
    lengths = tuple(float(f[1]) for f in flown)
    return RefineResult(PlanningCode.SUCCESS,
                        f'{len(cuts)} flight(s), {len(flown)} legs, {len(path)} points, '
                        f'length {sum(lengths):.1f}, longest flight {max(sortie_lengths):.1f} '
                        f'of at most {limit:.1f}',
                        tuple(f[0] for f in flown), tuple(path), lengths, float(sum(lengths)),
                        tuple(pts), tuple(warnings), tuple(cuts), tuple(sortie_lengths))


@dataclass(frozen=True)
class OrbitFit:
    """radii: per centre, the orbit radius to fly (the asked one where its circle is clear, a
    smaller clear one where not, 0: flown over, no circle of at least the minimum is clear);
    changed: the indices whose radius is not the asked one."""

    radii: tuple[float, ...]
    changed: tuple[int, ...]


def fit_orbits(grid: ObstacleGrid, centres_px, radius: float, min_radius: float) -> OrbitFit:
    """Orbits that stay clear of the grid's obstacles (their safety margin included): at each
    centre the largest radius in radius, radius - step, ... down to `min_radius` (step: 1/16 of
    the radius, at least 0.5) whose circle touches no occupied cell, else 0 (fly over the
    centre, which targets always leave free). Radii in the grid's units (metres)."""
    radius, min_radius = float(radius), float(min_radius)
    if not (math.isfinite(radius) and radius > 0):
        raise PlanningError(PlanningCode.INVALID_INPUT, f'orbit radius {radius} is not positive')
    if not (math.isfinite(min_radius) and 0 < min_radius):
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'minimum orbit radius {min_radius} is not positive')
    step = max(radius / 16.0, 0.5)
    smaller = max(0, int((radius - min_radius) / step + 1e-9))
    tries = [radius - k * step for k in range(smaller + 1)]
    radii = []
    for i, centre in enumerate(centres_px):
        x, y = _point(centre, f'orbit centre {i}')
        radii.append(next((r for r in tries if not grid.circle_touches_obstacle(x, y, r)), 0.0))
    return OrbitFit(tuple(radii), tuple(i for i, r in enumerate(radii) if r != radius))


def plan_route(home_px, targets_px, grid: ObstacleGrid, closed: bool, smooth: bool = True,
               time_budget_s: float = 0.3, goal_tolerance: Optional[float] = None,
               method: str = 'auto',
               neighbours: Optional[int] = NEIGHBOURS) -> RouteResult:
    """order_targets then refine_route; targets_px in the answer are in visiting order."""
    order = order_targets(home_px, targets_px, grid, closed, time_budget_s, goal_tolerance,
                          method, smooth, neighbours)
    if order.code != PlanningCode.SUCCESS:
        return RouteResult(order.code, order.message, targets_px=order.targets_px,
                           warnings=order.warnings)
    visit = [order.targets_px[i] for i in order.order]
    refined = refine_route(home_px, visit, grid, closed, smooth, goal_tolerance, order.order)
    warnings = order.warnings + tuple(w for w in refined.warnings if w not in order.warnings)
    return RouteResult(refined.code, refined.message, order.order, refined.legs, refined.path,
                       refined.leg_lengths, refined.total_length, tuple(visit), warnings,
                       order.method, order.optimal)


def replan_route(start_px, home_px, targets_px, grid: ObstacleGrid, to_home: bool,
                 skip: Sequence[int] = (), smooth: bool = True, time_budget_s: float = 0.3,
                 goal_tolerance: Optional[float] = None, method: str = 'auto',
                 neighbours: Optional[int] = NEIGHBOURS) -> RouteResult:
    """A new route for a mission in flight: from `start_px` (the vehicle) through every target
    whose index is not in `skip` (done or dropped), ordered anew on `grid`, then home when
    `to_home` (the start and home both fixed: `tsp.solve_fixed_end`), else ending at the last
    target (an open path). Every leg is refined as `refine_route` refines it.

    order: indices into `targets_px`, the targets left in visiting order; legs: start -> first
    target, ..., last target [-> home]; targets_px: the targets left as planned (moved out of
    obstacles, as `order_targets` moves them), in visiting order. Messages number targets by
    their index in `targets_px`. Nothing left to visit is NO_VIAPOINTS_GIVEN unless the route
    goes home (then it is the one leg home)."""
    count = len(targets_px)
    skipped = {int(i) for i in skip}
    outside = sorted(i for i in skipped if not 0 <= i < count)
    if outside:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'target(s) {outside} to skip are not '
                            f'among the {count} targets')
    left = [i for i in range(count) if i not in skipped]
    if not left and not to_home:
        return RouteResult(PlanningCode.NO_VIAPOINTS_GIVEN, 'no targets left to visit, and the '
                           'mission does not return home')
    warnings: list = []
    try:
        start, pts = _prepare(start_px, [targets_px[i] for i in left], grid, goal_tolerance,
                              warnings, 'the vehicle', ids=left)
        home = _point(home_px, 'home')
        if to_home and not grid.is_free(*home):
            raise _Failure(PlanningCode.GOAL_OCCUPIED, f'home {home} is inside an obstacle: the '
                           'mission cannot return there')
    except _Failure as f:
        return RouteResult(f.code, f.message, warnings=tuple(warnings))
    search = search_for(grid)
    stops = [start] + pts + ([home] if to_home else [])
    names = [f'target {i}' for i in left] + ['home'] * to_home
    dist, _exact = estimate_distances(search, stops, smooth, neighbours)
    unreachable = [names[k - 1] for k in range(1, len(stops)) if not math.isfinite(dist[0, k])]
    if unreachable:
        return RouteResult(PlanningCode.NO_VALID_PATH, 'no collision-free path from the vehicle '
                           f'to {", ".join(unreachable)}', warnings=tuple(warnings))
    result = tsp.solve_fixed_end(dist, method, time_budget_s) if to_home else \
        tsp.solve(dist, False, method, time_budget_s)
    nodes = [0] + [k + 1 for k in result.order] + ([len(stops) - 1] if to_home else [])
    legs, missing = [], []
    for a, b in zip(nodes, nodes[1:]):
        leg = search.astar(stops[a], stops[b], smooth)
        if leg is None:
            missing.append(names[b - 1])
        else:
            legs.append(leg)
    if missing:
        return RouteResult(PlanningCode.NO_VALID_PATH,
                           f'no collision-free path to {", ".join(missing)}',
                           warnings=tuple(warnings))
    path = list(legs[0].points)
    for leg in legs[1:]:
        path.extend(leg.points[1:])
    lengths = tuple(leg.length for leg in legs)
    order = tuple(left[k] for k in result.order)
    return RouteResult(PlanningCode.SUCCESS,
                       f'{len(order)} targets left from the vehicle'
                       f'{", then home" if to_home else ""}: {len(legs)} legs, length '
                       f'{sum(lengths):.1f}', order, tuple(leg.points for leg in legs),
                       tuple(path), lengths, float(sum(lengths)),
                       tuple(pts[k] for k in result.order), tuple(warnings), result.method,
                       result.optimal)


def warm_up() -> None:
    """Load (or, on a new machine, compile: ~10-20 s once, then cached) every numba kernel, so
    a node's first request is not the one that pays. Call once at node start.

    Runs every solver path (exact and ILS, open and closed, straight and A* legs, the sparse
    distances) on a small map and raises PlanningError(UNKNOWN) if one of them does not succeed."""
    grid = ObstacleGrid.from_obstacles(40, 40, 1.0, discs=[(20.0, 20.0, 5.0)],
                                       polygons=[[(37, 37), (39, 37), (37, 39)]], margin_m=1.0)
    ring = [(20.0 + 15.0 * math.cos(a), 20.0 + 15.0 * math.sin(a))
            for a in np.linspace(0.0, 2.0 * math.pi, tsp.EXACT_MAX_TARGETS + 2, endpoint=False)]
    search_for(grid).neighbour_distances([(2.0, 2.0)] + ring, 4)
    for n, method in ((3, 'exact'), (len(ring), 'ils')):
        for closed in (True, False):
            result = plan_route((2.0, 2.0), ring[:n], grid, closed)
            if result.code != PlanningCode.SUCCESS or result.method != method:
                raise PlanningError(PlanningCode.UNKNOWN, f'warm-up plan ({method}, closed '
                                    f'{closed}) failed: {result.code.name} {result.message}')
