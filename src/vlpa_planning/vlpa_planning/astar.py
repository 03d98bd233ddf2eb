"""Grid search on an `ObstacleGrid`: A*, multi-target Dijkstra, line of sight, path shortening.

Moves: 8-connected; a diagonal step needs both orthogonal neighbours free (no corner cutting).
The search runs on integer step costs (`integer_steps`: the shorter straight step is
STEP_UNITS, so each step is within 0.05 % of its ground length); lengths reported are always
measured in float ground units on the path found. A* uses the exact obstacle-free 8-connected
cost as heuristic (octile with per-axis steps), admissible and consistent, so its costs equal
Dijkstra's.

Line of sight is exact on closed cells: a segment is clear when no occupied cell (boundary
included) is touched; this is what A* steps satisfy too, so shortening keeps paths valid.

For many points, `neighbour_distances` searches only between each point and its k nearest:
straight where clear, else one Dijkstra per point bounded to BOUND_FACTOR times the longest
straight length it needs (A* past that). With points spread over the map each such search
covers about BOUND_FACTOR^2 * k / N of the grid, so all of them together settle O(k * cells)
cells whatever N (one near-full grid per point for `distance_matrix`: O(N * cells)); memory is
the per-cell workspaces plus O(N * k).

Compiled with numba (pinned numba==0.68.1): the search runs on a flat grid with a blocked border
(no bounds checks) and a bucket queue (Dial: O(1) push, pop and decrease-key), with
workspaces kept between calls and validated by an epoch stamp (nothing is cleared per call).
`cache=True` stores machine code next to this file (or in numba's user cache when that is
read-only), so only the first run on a machine pays the compile.
"""

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from vlpa_planning.grid import ObstacleGrid

_EPS = 1e-9
PAIRWISE_MAX_BLOCKED = 4
STEP_UNITS = 1000
NO_LIMIT = np.iinfo(np.int64).max // 4
BOUND_FACTOR = 2.0


@numba.njit(cache=True)
def _heuristic(r, c, gr, gc, sx, sy, sd):
    dr = abs(r - gr)
    dc = abs(c - gc)
    d = min(dr, dc)
    return d * sd + (dc - d) * sx + (dr - d) * sy


@numba.njit(cache=True, nogil=True)
def _search(free, width, start, goals, sx, sy, sd, use_heuristic, g, parent, stamp, closed,
            goal_stamp, epoch, head, pool_node, pool_next, pool_g, limit, settled):
    """Shortest paths (integer step costs sx, sy, sd) from `start` until every goal is settled,
    or until the least queue key exceeds `limit` (then every goal left costs more than it);
    indices are flat in the padded grid (`free`: uint8, one blocked cell of border all round,
    `width` cells a row). Adds the number of cells settled to settled[0].

    With `use_heuristic` (one goal) this is A*, else Dijkstra. The queue is a circular bucket
    queue (Dial) over head.size buckets, a power of two above twice the diagonal step, so
    every key in it lies within one turn of the cursor (keys never decrease: the heuristic is
    consistent). Buckets are singly linked lists of entries in a pool (reused through a free
    list, so recent entries stay in cache), popped last in, first out; an improved cell gets
    a new entry and its old one is skipped when popped. Returns the cost to each goal (-1 when
    unreachable), or None when the pool overflowed (the caller grows it and retries).
    Per-cell workspaces are valid where stamp == epoch; closed == epoch once settled.
    """
    mask = head.size - 1
    n_goals = goals.size
    remaining = 0
    for i in range(n_goals):
        if goal_stamp[goals[i]] != epoch:
            goal_stamp[goals[i]] = epoch
            remaining += 1
    gr = goals[0] // width
    gc = goals[0] % width
    stamp[start] = epoch
    g[start] = 0
    parent[start] = -1
    cur = 0
    if use_heuristic:
        cur = _heuristic(start // width, start % width, gr, gc, sx, sy, sd)
    free_list = -1
    used = 1
    live = 1
    # up, right, down, left, then the diagonals between k - 4 and k - 3 (mod 4)
    d_row = np.array([-1, 0, 1, 0, -1, 1, 1, -1])
    d_col = np.array([0, 1, 0, -1, 1, 1, -1, -1])
    offsets = d_row * width + d_col
    steps = np.array([sy, sx, sy, sx, sd, sd, sd, sd])
    head[cur & mask] = 0
    pool_node[0] = start
    pool_g[0] = 0
    pool_next[0] = -1
    while live > 0 and remaining > 0:
        b = cur & mask
        while head[b] < 0:
            cur += 1
            b = cur & mask
        k = head[b]
        head[b] = pool_next[k]
        node = pool_node[k]
        gn = pool_g[k]
        pool_next[k] = free_list
        free_list = k
        live -= 1
        if closed[node] == epoch or gn != g[node]:
            continue
        if cur > limit:
            break
        closed[node] = epoch
        settled[0] += 1
        if goal_stamp[node] == epoch:
            remaining -= 1
        r = node // width
        c = node - r * width
        for k in range(8):
            nb = node + offsets[k]
            if not free[nb]:
                continue
            if k >= 4 and not (free[node + offsets[k - 4]] and free[node + offsets[(k - 3) & 3]]):
                continue
            cand = gn + steps[k]
            if stamp[nb] != epoch:
                stamp[nb] = epoch
            elif closed[nb] == epoch or cand >= g[nb]:
                continue
            g[nb] = cand
            parent[nb] = node
            h = 0
            if use_heuristic:
                h = _heuristic(r + d_row[k], c + d_col[k], gr, gc, sx, sy, sd)
            e = free_list
            if e >= 0:
                free_list = pool_next[e]
            else:
                e = used
                used += 1
                if e >= pool_node.size:
                    head[:] = -1
                    return None
            bk = (cand + h) & mask
            pool_node[e] = nb
            pool_g[e] = cand
            pool_next[e] = head[bk]
            head[bk] = e
            live += 1
    if live > 0:
        head[:] = -1
    result = np.full(n_goals, -1, np.int64)
    for i in range(n_goals):
        if closed[goals[i]] == epoch:
            result[i] = g[goals[i]]
    return result


@numba.njit(cache=True)
def _chain_length(parent, goal, width, sx, sy, sd):
    """Ground length of the cell path from the search root to `goal` (float step lengths)."""
    total = 0.0
    node = goal
    while parent[node] != -1:
        step = node - parent[node]
        if step == width or step == -width:
            total += sy
        elif step == 1 or step == -1:
            total += sx
        else:
            total += sd
        node = parent[node]
    return total


@numba.njit(cache=True)
def _segment_clear(occ, u0, v0, u1, v1):
    """True when the segment (u, v in cell units: u = x / cell, v = y / cell) touches no
    occupied closed cell. Cells outside the grid do not block (endpoints are checked apart)."""
    n_rows, n_cols = occ.shape
    c_lo = int(math.floor(min(u0, u1) - _EPS))
    c_hi = int(math.floor(max(u0, u1) + _EPS))
    du = u1 - u0
    for c in range(max(c_lo, 0), min(c_hi, n_cols - 1) + 1):
        if abs(du) < 1e-12:
            va, vb = v0, v1
        else:
            ua = min(max(float(c), min(u0, u1)), max(u0, u1))
            ub = min(max(float(c + 1), min(u0, u1)), max(u0, u1))
            va = v0 + (ua - u0) / du * (v1 - v0)
            vb = v0 + (ub - u0) / du * (v1 - v0)
        r_lo = int(math.floor(min(va, vb) - _EPS))
        r_hi = int(math.floor(max(va, vb) + _EPS))
        for r in range(max(r_lo, 0), min(r_hi, n_rows - 1) + 1):
            if occ[r, c]:
                return False
    return True


@numba.njit(cache=True)
def _segments_clear(occ, u0, v0, u1, v1):
    """`_segment_clear` for each segment of the arrays."""
    out = np.empty(u0.size, np.bool_)
    for i in range(u0.size):
        out[i] = _segment_clear(occ, u0[i], v0[i], u1[i], v1[i])
    return out


@numba.njit(cache=True)
def _shorten(occ, us, vs):
    """Greedy string pulling: from each kept vertex jump to the farthest vertex in sight.
    Returns indices of the kept vertices (first and last always kept)."""
    n = us.size
    keep = np.empty(n, np.int64)
    k = 0
    i = 0
    keep[k] = 0
    k += 1
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not _segment_clear(occ, us[i], vs[i], us[j], vs[j]):
            j -= 1
        keep[k] = j
        k += 1
        i = j
    return keep[:k]


@numba.njit(cache=True)
def _tree_path(parent, goal, width, su, sv, gu, gv):
    """Cell-centre polyline (u, v in cell units) of the search tree from its root to `goal`,
    its first and last vertex replaced by the true start and goal points."""
    n = 0
    node = goal
    while node != -1:
        n += 1
        node = parent[node]
    us = np.empty(n)
    vs = np.empty(n)
    node = goal
    for i in range(n - 1, -1, -1):
        us[i] = node % width - 0.5
        vs[i] = node // width - 0.5
        node = parent[node]
    us[0], vs[0], us[n - 1], vs[n - 1] = su, sv, gu, gv
    return us, vs


@numba.njit(cache=True)
def _polyline_length(us, vs, keep, ex, ey):
    """Length of the polyline through vertices `keep`, (ex, ey) ground units per cell unit."""
    total = 0.0
    for i in range(keep.size - 1):
        a = keep[i]
        b = keep[i + 1]
        total += math.hypot((us[b] - us[a]) * ex, (vs[b] - vs[a]) * ey)
    return total


@numba.njit(cache=True, nogil=True)
def _tree_lengths(occ, parent, goals, width, su, sv, gus, gvs, smooth, ex, ey):
    """Ground length of the (shortened when `smooth`) tree path to each reached goal."""
    out = np.empty(goals.size)
    for i in range(goals.size):
        us, vs = _tree_path(parent, goals[i], width, su, sv, gus[i], gvs[i])
        keep = _shorten(occ, us, vs) if smooth else np.arange(us.size)
        out[i] = _polyline_length(us, vs, keep, ex, ey)
    return out


def integer_steps(steps: tuple[float, float, float]) -> tuple[int, int, int]:
    """Step costs (x, y, diagonal) as integers, the shorter straight step STEP_UNITS; the
    diagonal is kept within [max(x, y), x + y] so the octile heuristic stays consistent."""
    unit = min(steps[:2]) / STEP_UNITS
    ix, iy = (max(1, round(s / unit)) for s in steps[:2])
    return ix, iy, min(max(round(steps[2] / unit), ix, iy), ix + iy)


@dataclass(frozen=True)
class GridPath:
    """A path in pixel points (x, y) from start to goal, and its ground length."""

    points: tuple[tuple[float, float], ...]
    length: float


class GridSearch:
    """Searches on one `ObstacleGrid`; keeps workspaces so repeated queries allocate nothing big.

    The search runs on a flat copy of the grid with a blocked border (no bounds checks); cell
    (row, col) is index (row + 1) * (n_cols + 2) + col + 1 there. Not thread-safe: use one
    instance per thread.
    """

    def __init__(self, grid: ObstacleGrid):
        self.grid = grid
        self._occ = grid.occupied
        self._width = grid.n_cols + 2
        free = np.zeros((grid.n_rows + 2, self._width), np.uint8)
        free[1:-1, 1:-1] = ~grid.occupied
        self._free = free.reshape(-1)
        n = self._free.size
        self._g = np.zeros(n, np.int64)
        self._parent = np.zeros(n, np.int32)
        self._stamp = np.zeros(n, np.int32)
        self._closed = np.zeros(n, np.int32)
        self._goal_stamp = np.zeros(n, np.int32)
        self._epoch = 0
        self._steps = grid.step_lengths()
        self.step_units = integer_steps(self._steps)
        self._head = np.full(1 << int(2 * self.step_units[2] + 1).bit_length(), -1, np.int32)
        self._pool_for(min(n, 1 << 16))
        self._matrix_key = None
        self._matrix = None
        self._labels = None
        self._settled = np.zeros(1, np.int64)

    def _pool_for(self, capacity: int) -> None:
        self._pool_node = np.empty(capacity, np.int32)
        self._pool_next = np.empty(capacity, np.int32)
        self._pool_g = np.empty(capacity, np.int64)

    def _flat(self, p) -> int:
        row, col = self.grid.cell_of(p[0], p[1])
        return (row + 1) * self._width + col + 1

    @property
    def cells_settled(self) -> int:
        """Cells settled by all searches of this instance so far (a count of their work)."""
        return int(self._settled[0])

    def _run(self, start: int, goals: np.ndarray, use_heuristic: bool,
             limit: int = NO_LIMIT) -> np.ndarray:
        """Integer costs (step_units) to each goal, -1 where unreachable or past `limit`."""
        sx, sy, sd = self.step_units
        while True:
            self._epoch += 1
            costs = _search(self._free, self._width, start, goals, sx, sy, sd, use_heuristic,
                            self._g, self._parent, self._stamp, self._closed,
                            self._goal_stamp, self._epoch, self._head, self._pool_node,
                            self._pool_next, self._pool_g, limit, self._settled)
            if costs is not None:
                return costs
            self._pool_for(4 * self._pool_node.size)

    def _cells_to_points(self, goal: int, start_px, goal_px) -> list:
        cell = self.grid.cell_px
        us, vs = _tree_path(self._parent, goal, self._width, start_px[0] / cell,
                            start_px[1] / cell, goal_px[0] / cell, goal_px[1] / cell)
        pts = [((u * cell), (v * cell)) for u, v in zip(us.tolist(), vs.tolist())]
        pts[0] = (float(start_px[0]), float(start_px[1]))
        pts[-1] = (float(goal_px[0]), float(goal_px[1]))
        return pts

    def line_clear(self, p, q) -> bool:
        """True when the straight segment between pixel points p and q touches no occupied cell."""
        cell = self.grid.cell_px
        return bool(_segment_clear(self._occ, p[0] / cell, p[1] / cell, q[0] / cell, q[1] / cell))

    def shorten(self, points) -> list:
        """Any-angle shortening of a valid path: drops vertices while the shortcut is clear."""
        if len(points) <= 2:
            return list(points)
        cell = self.grid.cell_px
        arr = np.asarray(points, dtype=np.float64)
        keep = _shorten(self._occ, arr[:, 0] / cell, arr[:, 1] / cell)
        return [tuple(points[i]) for i in keep]

    def path_length(self, points) -> float:
        return sum(self.grid.ground_distance(a, b) for a, b in zip(points, points[1:]))

    def astar(self, start_px, goal_px, smooth: bool = True):
        """Shortest collision-free path between two free pixel points, or None if unreachable.

        A raw path runs start -> cell centres -> goal. The cell paths found each way (A* breaks
        its ties by direction) are the candidates; with `smooth` each is shortened from either
        end instead (greedy shortening from one end alone was 0.7 % longer on average, up to
        6 %, on blocked legs of a synthetic 8192 px area). The shortest candidate is the path:
        a leg has one length whichever way it is asked for, so the lengths ordering measures
        are those flown. The caller checks that both points are on the map and free.
        """
        if self.line_clear(start_px, goal_px):
            pts = [tuple(map(float, start_px)), tuple(map(float, goal_px))]
            return GridPath(tuple(pts), self.path_length(pts))
        forward = self._raw_path(start_px, goal_px)
        if forward is None:
            return None
        paths = [forward, self._raw_path(goal_px, start_px)[::-1]]
        if smooth:
            paths = [self.shorten(p) for p in paths] + \
                [self.shorten(p[::-1])[::-1] for p in paths]
        lengths = [self.path_length(p) for p in paths]
        best = int(np.argmin(lengths))
        return GridPath(tuple(paths[best]), lengths[best])

    def _raw_path(self, start_px, goal_px):
        """The A* cell path start -> cell centres -> goal, or None if unreachable."""
        goal = self._flat(goal_px)
        if self._run(self._flat(start_px), np.array([goal], np.int64), True)[0] < 0:
            return None
        return self._cells_to_points(goal, start_px, goal_px)

    def grid_cost_units(self, start_px, goal_px) -> int:
        """Least integer cost (`step_units`) of an 8-connected cell path between the cells of
        two points, -1 if there is none."""
        goal = self._flat(goal_px)
        return int(self._run(self._flat(start_px), np.array([goal], np.int64), True)[0])

    def grid_cost(self, start_px, goal_px) -> float:
        """Ground length of the cell path `grid_cost_units` finds (inf if none): within a
        factor (1 + e) / (1 - e) of the float-cost optimum, e = `rounding_error()`."""
        goal = self._flat(goal_px)
        if self._run(self._flat(start_px), np.array([goal], np.int64), True)[0] < 0:
            return math.inf
        return float(_chain_length(self._parent, goal, self._width, *self._steps))

    def rounding_error(self) -> float:
        """Largest relative error of the integer step costs against the ground steps."""
        unit = min(self._steps[:2]) / STEP_UNITS
        return max(abs(k * unit - s) / s for k, s in zip(self.step_units, self._steps))

    def distances_from(self, source_px, targets_px, smooth: bool = True) -> np.ndarray:
        """Ground lengths of collision-free paths from one point to many (inf if unreachable).

        Straight length where the segment is clear; otherwise the (shortened) shortest grid
        path (`_grid_lengths`, unbounded).
        """
        out = np.empty(len(targets_px))
        blocked = []
        for i, t in enumerate(targets_px):
            if self.line_clear(source_px, t):
                out[i] = self.grid.ground_distance(source_px, t)
            else:
                blocked.append(i)
        if blocked:
            out[blocked] = self._grid_lengths(source_px, [targets_px[i] for i in blocked],
                                              smooth, NO_LIMIT)
        return out

    def _grid_lengths(self, source_px, ends_px, smooth: bool, limit: int) -> np.ndarray:
        """Lengths of the (shortened) shortest grid paths from one point to each end, inf when
        there is none: one A* per end when at most PAIRWISE_MAX_BLOCKED (A* expands far fewer
        cells on open maps), else one Dijkstra that stops once every end is settled or its
        costs pass `limit` (step units); an end left past the limit gets its own A*."""
        cell = self.grid.cell_px
        start = self._flat(source_px)
        goals = np.array([self._flat(p) for p in ends_px], np.int64)
        ends = np.asarray(ends_px, np.float64).reshape(-1, 2) / cell
        if goals.size > PAIRWISE_MAX_BLOCKED:
            out = self._tree_lengths_to(source_px, start, goals, ends, False, limit, smooth)
            pairwise = np.flatnonzero(np.isinf(out)) if limit < NO_LIMIT else []
        else:
            out = np.empty(goals.size)
            pairwise = range(goals.size)
        for k in pairwise:
            out[k] = self._tree_lengths_to(source_px, start, goals[k:k + 1], ends[k:k + 1],
                                           True, NO_LIMIT, smooth)[0]
        return out

    def _tree_lengths_to(self, source_px, start, goals, ends, use_heuristic, limit, smooth):
        reached = self._run(start, goals, use_heuristic, limit) >= 0
        out = np.full(goals.size, np.inf)
        if reached.any():
            cell = self.grid.cell_px
            mx, my = self.grid.metres_per_px
            out[reached] = _tree_lengths(self._occ, self._parent, goals[reached], self._width,
                                         source_px[0] / cell, source_px[1] / cell,
                                         ends[reached, 0], ends[reached, 1], smooth,
                                         cell * mx, cell * my)
        return out

    def components_of(self, points_px) -> np.ndarray:
        """Label of the connected free region holding each pixel point on the map (0 where its
        cell is occupied). Diagonal steps never cut corners, so two free cells are connected
        exactly when a chain of edge-sharing free cells joins them."""
        if self._labels is None:
            self._labels = ndimage.label(~self._occ)[0]
        pts = np.asarray(points_px, np.float64).reshape(-1, 2)
        cells = np.floor(pts / self.grid.cell_px).astype(np.int64)
        return self._labels[cells[:, 1], cells[:, 0]]

    def neighbour_distances(self, points_px, k: int, smooth: bool = True):
        """Collision-free path lengths between each point and its k nearest (by ground
        distance): (pairs, lengths), pairs an (E, 2) array of point indices i < j, E <= N * k.

        Straight where the segment is clear, inf between unconnected free regions; the blocked
        pairs of each lower index share one search (`_grid_lengths`), bounded to BOUND_FACTOR
        times their longest straight length. Points must lie on free cells of the map.
        """
        pts = np.asarray(points_px, np.float64).reshape(-1, 2)
        n = len(pts)
        if n < 2:
            return np.empty((0, 2), np.int64), np.empty(0)
        ground = pts * np.asarray(self.grid.metres_per_px)
        _, near = cKDTree(ground).query(ground, min(k, n - 1) + 1)
        pairs = np.sort(np.column_stack([np.repeat(np.arange(n), near.shape[1]),
                                         near.reshape(-1)]), axis=1)
        pairs = np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)
        a, b = pairs.T
        lengths = np.hypot(*(ground[b] - ground[a]).T)
        comp = self.components_of(pts)
        joined = comp[a] == comp[b]
        lengths[~joined] = np.inf
        uv = pts / self.grid.cell_px
        blocked = np.flatnonzero(joined & ~_segments_clear(self._occ, uv[a, 0], uv[a, 1],
                                                           uv[b, 0], uv[b, 1]))
        unit = min(self._steps[:2]) / STEP_UNITS
        for group in np.split(blocked, np.flatnonzero(np.diff(a[blocked])) + 1):
            if group.size:
                limit = int(BOUND_FACTOR * lengths[group].max() / unit) + 2 * self.step_units[2]
                lengths[group] = self._grid_lengths(pts[a[group[0]]], pts[b[group]], smooth,
                                                    limit)
        return pairs, lengths

    def distance_matrix(self, points, smooth: bool = True) -> np.ndarray:
        """Symmetric matrix of collision-free path lengths between pixel points (inf when
        unreachable): straight where clear, else the (shortened) shortest grid path from the
        lower index. The last matrix is kept, so asking again for the same points is free."""
        key = (tuple((float(p[0]), float(p[1])) for p in points), bool(smooth))
        if key != self._matrix_key:
            n = len(points)
            dist = np.zeros((n, n))
            for i in range(n - 1):
                dist[i, i + 1:] = self.distances_from(points[i], points[i + 1:], smooth)
            dist += dist.T
            dist.flags.writeable = False
            self._matrix_key, self._matrix = key, dist
        return self._matrix
