"""Visiting order of targets from home: closed tour (return home) or open path, deterministic.

The input is a symmetric (N+1)x(N+1) matrix of path lengths, row/column 0 = home. A route is an
array home, t1..tN, END with both ends fixed: END is home again for a closed tour and a node at
distance 0 from everything for an open path, so one local search serves both.
`solve_fixed_end` orders an open path whose far end is given too (a vehicle in flight back
home) on the same solvers.

Solvers: `exact` (Held-Karp dynamic programming, N <= EXACT_MAX_TARGETS); `ils` (nearest
neighbour start, then Lin-Kernighan chains of 2-opt flips (up to LK_DEPTH deep, LK_BREADTH first
steps tried), Or-opt and the 3-opt moves those chains cannot make (a segment of any length moved
between two candidates), with don't-look bits (the first local search repeated from every node
until a pass finds nothing), over candidate lists of the CANDIDATES alpha-nearest nodes (alpha
from the minimum 1-tree under the node penalties pi of a subgradient ascent on the Held-Karp
bound, as in LKH, which keeps the links between clusters); then WALKS walks of iterated local
search from that first local optimum, each with its own kick seed and in its own thread (the
kicks release the GIL); after every KICKS_PER_CALL kicks the walks' best routes are recombined
by partition crossover (GPX, Whitley et al.: where both routes cross a part of the plane as
paths joining the same ends, the child takes the shorter), and a child shorter than all of
them becomes every walk's best; the shortest best route wins (the first walk's on a tie). A
walk makes seeded double-bridge kicks, re-optimised around their eight touched nodes only and
undone over the positions they changed when rejected. A kick puts three adjacent segments in
reverse order, each kept as it runs (a B C D y -> a D C B y: four edges changed, which the
Lin-Kernighan chains seldom undo, unlike the swap of two segments, a sequential 3-opt move they
mostly reverted); the segments have 1..KICK_SEGMENT nodes, or (LONG_KICK_SHARE of the kicks) the
cuts are at four long edges anywhere, which reorders whole clusters without breaking them. A kick
is kept when not longer, or longer by g with probability exp(-g / T) (T: TEMPERATURE x the median
edge of the first local optimum); the search goes back to the best route after RESET kicks in a
row without a new best, and returns the best. Counted (at most a number of kicks, and stopping
after a run of kicks that found nothing shorter, per walk) so the result is reproducible:
KICKS_PER_SECOND kicks per walk and second of budget, and a larger budget runs the same kicks and
more, so it never gives a longer route; the wall clock caps the search at CAP_FACTOR times the
budget and the result says so when it does); `fast_tsp` (the fast-tsp package, pinned
fast-tsp==0.2.2, an Or-opt/LK solver; time-bounded and seeded randomly, so it is not
reproducible).
"""

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np

from vlpa_planning.errors import PlanningCode, PlanningError

EXACT_MAX_TARGETS = 12
CANDIDATES = 8
LK_DEPTH = 10
LK_BREADTH = 3
KICKS_PER_SECOND = 4200
MIN_KICKS = 200
KICKS_PER_CALL = 128
WALKS = 2
CAP_FACTOR = 4.0
MIN_STALL_KICKS = 50
KICK_SEGMENT = 30
LONG_KICK_SHARE = 0.3
LONG_EDGE_RANK = 4
LONG_EDGE_TRIES = 150
PI_ROUNDS = 100
PI_GRAPH = 10
PI_PATIENCE = 5
TEMPERATURE = 0.1
RESET = 300
FUSIONS = 3


@dataclass(frozen=True)
class TspResult:
    """order: target indices 0..N-1 (home excluded) in visiting order; cost includes the return
    leg when closed; optimal: proven optimal (exact solver); capped: the wall clock
    (CAP_FACTOR x the budget) cut the search short (then the result may depend on machine
    speed)."""

    order: tuple[int, ...]
    cost: float
    method: str
    optimal: bool
    capped: bool


def route_cost(dist: np.ndarray, order, closed: bool) -> float:
    """Length of home -> order (target indices) [-> home]."""
    nodes = [0] + [i + 1 for i in order]
    cost = sum(dist[a, b] for a, b in zip(nodes, nodes[1:]))
    if closed and len(nodes) > 1:
        cost += dist[nodes[-1], 0]
    return float(cost)


def solve(dist, closed: bool, method: str = 'auto', time_budget_s: float = 0.3,
          kicks: int | None = None, stall_kicks: int | None = None, seed: int = 0) -> TspResult:
    """Order the N targets of a (N+1)x(N+1) symmetric distance matrix (index 0 = home).

    method: 'auto' (exact up to EXACT_MAX_TARGETS, else 'ils'), 'exact', 'ils', 'fast_tsp'.
    kicks: most ILS perturbations of each of the WALKS walks (default KICKS_PER_SECOND *
    time_budget_s, at least MIN_KICKS); stall_kicks: a walk stops early after this many
    perturbations in a row found nothing shorter (default N^2 / 10, at least MIN_STALL_KICKS:
    small cases settle at once, large ones improve rarely but steadily). Both are counts, so
    the result does not depend on machine speed unless the wall clock cuts in at CAP_FACTOR *
    time_budget_s (then `capped`).
    seed: the ILS kicks' random seed (0 to 4000); each seed gives its own reproducible tour, so
    a benchmark can average over several.
    """
    if not 0 <= seed <= 4000:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'TSP seed must be 0..4000, got {seed}')
    return _solve(_check_matrix(dist), closed, method, time_budget_s, kicks, stall_kicks, 0.0,
                  seed)


def _solve(dist, closed, method, time_budget_s, kicks, stall_kicks, offset,
           seed=0) -> TspResult:
    """`solve` on a checked matrix whose edges all carry `offset` but those of length 0 (the
    ILS takes its temperature from the edges less it)."""
    n = dist.shape[0] - 1
    if method == 'auto':
        method = 'exact' if n <= EXACT_MAX_TARGETS else 'ils'
    if n <= 1:
        order = tuple(range(n))
        return TspResult(order, route_cost(dist, order, closed), method, True, False)
    if method == 'exact':
        if n > 16:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'exact TSP on {n} targets is too large (max 16)')
        order = tuple(int(i) - 1 for i in _held_karp(dist, closed))
        return TspResult(order, route_cost(dist, order, closed), 'exact', True, False)
    if method == 'ils':
        if kicks is None:
            kicks = max(MIN_KICKS, int(KICKS_PER_SECOND * time_budget_s))
        if stall_kicks is None:
            stall_kicks = max(MIN_STALL_KICKS, n * n // 10)
        order, capped = _ils(dist, closed, time_budget_s, kicks, stall_kicks, offset, seed)
        return TspResult(order, route_cost(dist, order, closed), 'ils', False, capped)
    if method == 'fast_tsp':
        order = _fast_tsp(dist, closed, time_budget_s)
        return TspResult(order, route_cost(dist, order, closed), 'fast_tsp', False, False)
    raise PlanningError(PlanningCode.INVALID_INPUT, f'unknown TSP method {method!r}')


def solve_fixed_end(dist, method: str = 'auto', time_budget_s: float = 0.3) -> TspResult:
    """Order the targets of a symmetric (N+2)x(N+2) matrix on an open path from node 0 to node
    N+1, both ends fixed (from a vehicle in flight back home, say).

    Solved by `solve` as a closed tour through all N+2 nodes in which the edge between the two
    ends is forced: it alone keeps length 0 while every other edge gains more than any route's
    length, so every tour without it is longer than every tour with it. order: target indices
    0..N-1 (nodes 1..N) from node 0 on; cost: the open path's length, end included."""
    dist = _check_matrix(dist)
    if dist.shape[0] < 2:
        raise PlanningError(PlanningCode.INVALID_INPUT, 'a path with a fixed end needs both '
                            f'ends in the matrix, got shape {dist.shape}')
    end = dist.shape[0] - 1
    offset = float(dist.max()) * dist.shape[0] + 1.0
    forced = dist + offset
    np.fill_diagonal(forced, 0.0)
    forced[0, end] = forced[end, 0] = 0.0
    result = _solve(forced, True, method, time_budget_s, None, None, offset)
    order = list(result.order)  # tour nodes 1..N+1 as 0..N: N is the fixed end
    if order[0] == end - 1:
        order.reverse()
    order = tuple(order[:-1])
    nodes = [0] + [i + 1 for i in order] + [end]
    cost = float(sum(dist[a, b] for a, b in zip(nodes, nodes[1:])))
    return TspResult(order, cost, result.method, result.optimal, result.capped)


def _check_matrix(dist) -> np.ndarray:
    dist = np.asarray(dist, dtype=np.float64)
    if dist.ndim != 2 or dist.shape[0] != dist.shape[1] or dist.shape[0] < 1:
        raise PlanningError(PlanningCode.INVALID_INPUT,
                            f'distance matrix must be square, got shape {dist.shape}')
    dist = np.ascontiguousarray(dist)
    problem = _matrix_problem(dist)
    if problem:
        raise PlanningError(PlanningCode.INVALID_INPUT, 'distance matrix must be ' + (
            'finite and non-negative' if problem == 1 else 'symmetric'))
    return dist


@numba.njit(cache=True)
def _matrix_problem(dist):
    """0 when fine, 1 when an entry is negative or not finite, 2 when not symmetric (beyond
    1e-9 of the largest entry); one pass without temporaries."""
    m = dist.shape[0]
    top = 0.0
    for i in range(m):
        for j in range(m):
            x = dist[i, j]
            if not (0.0 <= x < np.inf):
                return 1
            top = max(top, x)
    tol = 1e-9 * (1.0 + top)
    for i in range(m):
        for j in range(i + 1, m):
            if abs(dist[i, j] - dist[j, i]) > tol:
                return 2
    return 0


@numba.njit(cache=True, nogil=True)
def _held_karp(dist, closed):
    """Optimal node order (1..n) from node 0; closed adds the leg back to 0."""
    n = dist.shape[0] - 1
    full = (1 << n) - 1
    dp = np.full((1 << n, n), np.inf)
    back = np.full((1 << n, n), -1, np.int64)
    for j in range(n):
        dp[1 << j, j] = dist[0, j + 1]
    bit_index = np.zeros(1 << n, np.int64)
    for k in range(n):
        bit_index[1 << k] = k
    for mask in range(1, full + 1):
        for j in range(n):
            cur = dp[mask, j]
            if not (mask >> j) & 1 or cur == np.inf:
                continue
            rest = full ^ mask
            while rest:
                low = rest & -rest
                rest ^= low
                k = bit_index[low]
                nm = mask | low
                cand = cur + dist[j + 1, k + 1]
                if cand < dp[nm, k]:
                    dp[nm, k] = cand
                    back[nm, k] = j
    best = np.inf
    last = 0
    for j in range(n):
        total = dp[full, j] + (dist[j + 1, 0] if closed else 0.0)
        if total < best:
            best = total
            last = j
    order = np.empty(n, np.int64)
    mask = full
    for i in range(n - 1, -1, -1):
        order[i] = last + 1
        prev = back[mask, last]
        mask &= ~(1 << last)
        last = prev
    return order


def _extended(dist: np.ndarray, closed: bool) -> np.ndarray:
    """Adds END (index N+1): a copy of home when closed, distance 0 to all when open."""
    n1 = dist.shape[0]
    ext = np.zeros((n1 + 1, n1 + 1))
    ext[:n1, :n1] = dist
    if closed:
        ext[n1, :n1] = dist[0]
        ext[:n1, n1] = dist[:, 0]
    return ext


@numba.njit(cache=True)
def _nearest_neighbour(d):
    m = d.shape[0]
    route = np.empty(m, np.int64)
    used = np.zeros(m, np.bool_)
    route[0] = 0
    route[m - 1] = m - 1
    used[0] = True
    used[m - 1] = True
    for i in range(1, m - 1):
        best = -1
        best_d = np.inf
        for j in range(1, m - 1):
            if not used[j] and d[route[i - 1], j] < best_d:
                best_d = d[route[i - 1], j]
                best = j
        route[i] = best
        used[best] = True
    return route


@numba.njit(cache=True)
def _reverse(route, pos, i, j, span):
    """Reverses route[i..j]; span[0..1] grows to cover the positions changed."""
    span[0] = min(span[0], i)
    span[1] = max(span[1], j)
    while i < j:
        a = route[i]
        b = route[j]
        route[i] = b
        pos[b] = i
        route[j] = a
        pos[a] = j
        i += 1
        j -= 1


@numba.njit(cache=True, inline='always')
def _flipped(flips, n, q):
    """Where position q of the route goes under the first n flips (flips[2 k], flips[2 k + 1]:
    the positions reversed by flip k, counted after the flips before it)."""
    for k in range(n):
        i = flips[2 * k]
        j = flips[2 * k + 1]
        if i <= q <= j:
            q = i + j - q
    return q


@numba.njit(cache=True, inline='always')
def _unflipped(flips, n, q):
    """The route position that the first n flips move to position q (`_flipped` undone)."""
    for k in range(n - 1, -1, -1):
        i = flips[2 * k]
        j = flips[2 * k + 1]
        if i <= q <= j:
            q = i + j - q
    return q


@numba.njit(cache=True)
def _lk_chain(d, route, pos, nbr, t1, t2, first, span, flips, added, chain):
    """One Lin-Kernighan chain of 2-opt flips from the route edge (t1, t2).

    Each step removes the edge (t1, cur) (cur = t2 at first), adds (cur, c) for a candidate c
    of cur and removes (t4, c), t4 being c's neighbour on the side that keeps one route, which
    closes it with (t4, t1); cur becomes t4. The first c is `first`, later ones the best by
    d(t4, c) - d(cur, c), while the removed-minus-added length stays above the best shortening
    found; an edge added in the chain is not removed again. The flips are only recorded
    while the chain runs (positions are read through them) and those up to the shortest
    route are applied at the end. Returns (length change, flips kept); chain[:2 k + 2] holds
    the nodes of the k flips kept, flips and added (2 * LK_DEPTH slots) are workspaces."""
    last = route.size - 1
    cum = 0.0
    best = -1e-10
    kept = 0
    n = 0
    cur = t2
    chain[0] = t1
    chain[1] = t2
    p = pos[t1]
    side = 1 if p < last and route[p + 1] == cur else -1
    while n < LK_DEPTH:
        g_open = d[t1, cur] - cum
        bc = -1
        b4 = -1
        bq = -1
        bval = -np.inf
        for k in range(nbr.shape[1]):
            c = nbr[cur, k]
            dcc = d[cur, c]
            if g_open - dcc <= 1e-10 - best:
                break
            if c == t1 or (n == 0 and c != first):
                continue
            q4 = _flipped(flips, n, pos[c]) - side
            if q4 < 0 or q4 > last:
                continue
            t4 = route[_unflipped(flips, n, q4)]
            if t4 == cur:
                continue
            tabu = False
            for e in range(n):
                x, y = added[2 * e], added[2 * e + 1]
                if (x == t4 and y == c) or (x == c and y == t4):
                    tabu = True
                    break
            if not tabu and d[t4, c] - dcc > bval:
                bval = d[t4, c] - dcc
                bc = c
                b4 = t4
                bq = q4
        if bc < 0:
            break
        e1 = min(p, p + side)
        e2 = min(bq, bq + side)
        i, j = min(e1, e2) + 1, max(e1, e2)
        flips[2 * n], flips[2 * n + 1] = i, j
        if i <= p <= j:  # t1 moves, to the other side of the new cur
            p = i + j - p
            side = -side
        added[2 * n], added[2 * n + 1] = cur, bc
        cum += d[cur, bc] + d[b4, t1] - d[t1, cur] - d[b4, bc]
        chain[2 * n + 2], chain[2 * n + 3] = bc, b4
        n += 1
        if cum < best:
            best = cum
            kept = n
        cur = b4
    for k in range(kept):
        _reverse(route, pos, flips[2 * k], flips[2 * k + 1], span)
    return best, kept


@numba.njit(cache=True, inline='always')
def _first_value(d, route, pos, t2, c, side):
    """d(t4, c) - d(t2, c) of a first LK step from t2 to c, t4 = c's neighbour against side."""
    return d[route[pos[c] - side], c] - d[t2, c]


@numba.njit(cache=True)
def _try_lk(d, route, pos, nbr, t1, span, gain, out, flips, added, firsts):
    """Lin-Kernighan move from t1: for each route neighbour t2 of t1, _lk_chain from up to
    LK_BREADTH first steps (best d(t4, c) - d(t2, c) first). The first chain that shortens
    the route is kept, its length change added to gain[0] and its nodes written to out (the
    rest of out -1); out is all -1 when nothing shortened. firsts: a workspace as wide as
    nbr."""
    last = route.size - 1
    p = pos[t1]
    for side in (1, -1):
        if p + side < 0 or p + side > last:
            continue
        t2 = route[p + side]
        nf = 0
        for k in range(nbr.shape[1]):
            c = nbr[t2, k]
            if d[t1, t2] - d[t2, c] <= 1e-10:
                break
            q4 = pos[c] - side
            if c == t1 or q4 < 0 or q4 > last or route[q4] == t2:
                continue
            # insertion into firsts[:nf], by decreasing d(t4, c) - d(t2, c)
            value = _first_value(d, route, pos, t2, c, side)
            j = nf
            while j > 0 and _first_value(d, route, pos, t2, firsts[j - 1], side) < value:
                firsts[j] = firsts[j - 1]
                j -= 1
            firsts[j] = c
            nf += 1
        for r in range(min(nf, LK_BREADTH)):
            best, kept = _lk_chain(d, route, pos, nbr, t1, t2, firsts[r], span, flips, added,
                                   out)
            if kept > 0:
                gain[0] += best
                out[2 * kept + 2:] = -1
                return
    out[:] = -1


@numba.njit(cache=True)
def _move_segment(route, pos, s, e, g, rev, span, buf):
    """Moves route[s..e] (reversed if rev) into the gap after position g (g > e or g < s - 1);
    span grows to cover the positions changed, buf is a workspace of route.size."""
    length = e - s + 1
    for i in range(length):
        buf[i] = route[e - i] if rev else route[s + i]
    if g > e:
        for i in range(e + 1, g + 1):
            route[i - length] = route[i]
        lo, hi, at = s, g, g - length + 1
    else:
        for i in range(s - 1, g, -1):
            route[i + length] = route[i]
        lo, hi, at = g + 1, e, g + 1
    for i in range(length):
        route[at + i] = buf[i]
    for i in range(lo, hi + 1):
        pos[route[i]] = i
    span[0] = min(span[0], lo)
    span[1] = max(span[1], hi)


@numba.njit(cache=True)
def _try_or_opt(d, route, pos, nbr, a, span, total, out, buf):
    """Best improving move of a segment of 1..3 nodes starting or ending at a, reinserted
    (either way round) next to a candidate of its end nodes; applied if found (its length
    change added to total[0], the positions changed to span). Touched nodes go to out (-1s
    when nothing improved); buf is a workspace of at least 3 slots."""
    last = route.size - 1
    out[:] = -1
    ia = pos[a]
    if ia == 0 or ia == last:
        return
    best = -1e-10
    bs = -1
    be = -1
    bk = -1
    brev = False
    for seg_len in range(1, 4):
        for side in range(2):
            s = ia if side == 0 else ia - seg_len + 1
            e = s + seg_len - 1
            if s < 1 or e > last - 1:
                continue
            p = route[s - 1]
            q = route[e + 1]
            first = route[s]
            end = route[e]
            gain = d[p, first] + d[end, q] - d[p, q]
            if gain <= 1e-10:
                continue
            for t in range(2):
                x = first if t == 0 else end
                for k in range(nbr.shape[1]):
                    c = nbr[x, k]
                    if c < 0 or d[x, c] >= gain:
                        break
                    j = pos[c]
                    if s <= j <= e:
                        continue
                    for nb_side in range(2):
                        # insert between (u, v) = (route[j], route[j+1]) or (route[j-1], route[j])
                        if nb_side == 0:
                            if j == last:
                                continue
                            ju = j
                        else:
                            if j == 0:
                                continue
                            ju = j - 1
                        if ju == s - 1 or ju == e:
                            continue
                        u = route[ju]
                        v = route[ju + 1]
                        add_fwd = d[u, first] + d[end, v] - d[u, v]
                        add_rev = d[u, end] + d[first, v] - d[u, v]
                        rev = add_rev < add_fwd
                        delta = min(add_fwd, add_rev) - gain
                        if delta < best:
                            best = delta
                            bs = s
                            be = e
                            bk = ju
                            brev = rev
                            out[0] = p
                            out[1] = q
                            out[2] = first
                            out[3] = end
                            out[4] = u
                            out[5] = v
    if bs < 0:
        out[:] = -1
        return
    _move_segment(route, pos, bs, be, bk, brev, span, buf)
    total[0] += best


@numba.njit(cache=True)
def _try_or3opt(d, route, pos, nbr, t1, span, total, out, buf):
    """Best improving 3-opt move from the route edge (t1, t2) of the kinds the chains of 2-opt
    flips cannot make, a segment of any length moved elsewhere; applied if found.

    The edge (t3, t4) is removed with t3 a candidate of t2 and t4 the neighbour of t3 that
    2-opt cannot use (the way from t1 to t2 goes on from t3 to t4), (t2, t3) added; then (t5,
    t6) removed with t5 a candidate of t4, (t4, t5) and (t6, t1) added. With t3 ahead of t2,
    the loop t2 .. t3 is opened at t5 and put back between t1 and t4 (t5 inside it; t6 either
    neighbour of t5, the other one reversing both parts); with t3 behind t1, the segment t4 ..
    t1 moves between t5 and t6 (t5 anywhere else). Its length change goes to total[0], its six
    nodes to out (-1s when nothing improved); buf is a workspace of route.size."""
    last = route.size - 1
    out[:] = -1
    p1 = pos[t1]
    best = -1e-10
    kind = -1
    bdir = 0
    for dr in (1, -1):
        p2 = p1 + dr
        if p2 < 0 or p2 > last:
            continue
        t2 = route[p2]
        for k3 in range(nbr.shape[1]):
            t3 = nbr[t2, k3]
            g1 = d[t1, t2] - d[t2, t3]
            if g1 <= 1e-10:
                break
            p3 = pos[t3]
            p4 = p3 + dr
            if t3 == t1 or p4 < 0 or p4 > last:
                continue
            t4 = route[p4]
            ahead = (p3 - p2) * dr > 0
            # the loop t2 .. t3 (ahead) or the segment t4 .. t1, as positions lo..hi
            lo, hi = (min(p2, p3), max(p2, p3)) if ahead else (min(p4, p1), max(p4, p1))
            g2 = g1 + d[t3, t4]
            for k5 in range(nbr.shape[1]):
                t5 = nbr[t4, k5]
                if g2 - d[t4, t5] <= 1e-10:
                    break
                p5 = pos[t5]
                if ahead != (lo <= p5 <= hi) or not ahead and (t5 == t2 or t5 == t3):
                    continue
                for side in (1, -1):
                    p6 = p5 + side * dr
                    if p6 < 0 or p6 > last:
                        continue
                    t6 = route[p6]
                    if ahead and (t5 == t3 and side == 1 or t5 == t2 and side == -1):
                        continue
                    if not ahead and lo <= p6 <= hi:
                        continue
                    delta = d[t5, t4] + d[t6, t1] - d[t5, t6] - g2
                    if delta < best:
                        best = delta
                        kind = (0 if side == 1 else 1) if ahead else 2
                        out[0], out[1], out[2], out[3], out[4], out[5] = t1, t2, t3, t4, t5, t6
                        bdir = dr
    if kind < 0:
        return
    p2, p3, p4, p5, p6 = pos[out[1]], pos[out[2]], pos[out[3]], pos[out[4]], pos[out[5]]
    if kind == 0:  # t1 t2 .. t5 t6 .. t3 t4 -> t1 t6 .. t3 t2 .. t5 t4
        if bdir == 1:
            _move_segment(route, pos, p2, p5, p3, False, span, buf)
        else:
            _move_segment(route, pos, p5, p2, p4, False, span, buf)
    elif kind == 1:  # t1 t2 .. t6 t5 .. t3 t4 -> t1 t6 .. t2 t3 .. t5 t4
        _reverse(route, pos, min(p2, p6), max(p2, p6), span)
        _reverse(route, pos, min(p5, p3), max(p5, p3), span)
    else:  # the segment t4 .. t1 between t5 and t6, t4 next to t5
        s, e = min(p4, p1), max(p4, p1)
        g = min(p5, p6)
        first = out[3] if route[g] == out[4] else out[0]
        _move_segment(route, pos, s, e, g, route[s] != first, span, buf)
    total[0] += best


@numba.njit(cache=True, nogil=True)
def _local_search(d, route, pos, nbr, queue_nodes, queued, span, gain, buf, seg):
    """Don't-look-bit local search (Lin-Kernighan moves, then Or-opt, then 3-opt segment
    moves); `queued` marks nodes to examine (all of queue_nodes). Adds the length change to
    gain[0] and widens span to the positions changed; buf is a ring of at least
    queue_nodes.size slots, seg a workspace of route.size."""
    touched = np.empty(2 * LK_DEPTH + 2, np.int64)
    flips = np.empty(2 * LK_DEPTH, np.int64)
    added = np.empty(2 * LK_DEPTH, np.int64)
    firsts = np.empty(nbr.shape[1], np.int64)
    head = 0
    count = queue_nodes.size
    buf[:count] = queue_nodes
    while head < count:
        a = buf[head % buf.size]
        head += 1
        queued[a] = False
        improved = True
        while improved:
            improved = False
            _try_lk(d, route, pos, nbr, a, span, gain, touched, flips, added, firsts)
            if touched[0] < 0:
                _try_or_opt(d, route, pos, nbr, a, span, gain, touched[:6], seg)
            if touched[0] < 0:
                _try_or3opt(d, route, pos, nbr, a, span, gain, touched[:6], seg)
            if touched[0] >= 0:
                improved = True
                for t in touched:
                    if t >= 0 and not queued[t]:
                        queued[t] = True
                        buf[count % buf.size] = t
                        count += 1


@numba.njit(cache=True)
def _cost(d, route):
    total = 0.0
    for i in range(route.size - 1):
        total += d[route[i], route[i + 1]]
    return total


@numba.njit(cache=True, inline='always')
def _find(parent, v):
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


@numba.njit(cache=True)
def _paths(route, label, pair):
    """For each node v that begins or ends one of the paths in which the closed route crosses
    v's component (label[v] >= 0), pair[v] = the path's other end. False when a single
    component holds every node (there is nothing to recombine)."""
    m = route.size
    i0 = -1
    for i in range(m):
        if label[route[i]] != label[route[i - 1]]:
            i0 = i
            break
    if i0 < 0:
        return False
    start = -1
    for k in range(m):
        i = (i0 + k) % m
        v = route[i]
        if label[v] < 0:
            continue
        if label[route[i - 1]] != label[v]:
            start = v
        if label[route[(i + 1) % m]] != label[v]:
            pair[start], pair[v] = v, start
    return True


@numba.njit(cache=True)
def _partition_crossover(d, a, b):
    """A route of a's and b's edges no longer than a (both from home to END, closed by END ->
    home); pass the shorter as a.

    The edges of one route and not the other split into connected components. A component is
    feasible when a and b cross it as paths joining the same pairs of ends; then either
    route's paths can be put into the other, and the child takes b's where they are shorter,
    a's everywhere else. An infeasible component is fused with the path of shared edges from
    one of its ends when that path leads back to it (first round), or to any infeasible
    component (later rounds), and tested again, FUSIONS times at most (GPX2's fusion)."""
    m = a.size
    an = np.empty((m, 2), np.int64)
    bn = np.empty((m, 2), np.int64)
    at = np.empty(m, np.int64)
    for i in range(m):
        an[a[i], 0], an[a[i], 1] = a[i - 1], a[(i + 1) % m]
        bn[b[i], 0], bn[b[i], 1] = b[i - 1], b[(i + 1) % m]
        at[a[i]] = i
    parent = np.arange(m)
    inside = np.zeros(m, np.bool_)
    for v in range(m):
        for k in range(2):
            for x, other in ((an[v, k], bn), (bn[v, k], an)):
                if x != other[v, 0] and x != other[v, 1]:
                    inside[v] = True
                    r, s = _find(parent, v), _find(parent, x)
                    parent[max(r, s)] = min(r, s)
    label = np.full(m, -1, np.int64)
    fused_label = np.empty(m, np.int64)
    pair_a = np.empty(m, np.int64)
    pair_b = np.empty(m, np.int64)
    feasible = np.empty(m, np.bool_)
    for fusion in range(FUSIONS + 1):
        for v in range(m):
            fused_label[v] = _find(parent, v) if inside[v] else -1
        pair_a[:] = -1
        pair_b[:] = -1
        if not (_paths(a, fused_label, pair_a) and _paths(b, fused_label, pair_b)):
            if fusion == 0:
                return a.copy()
            break  # all fused into one: the components before
        label[:] = fused_label
        feasible[:] = True
        for v in range(m):
            if label[v] >= 0 and pair_a[v] != pair_b[v]:
                feasible[label[v]] = False
        if fusion == FUSIONS:
            break
        fused = False
        for v in range(m):
            if label[v] < 0 or pair_a[v] < 0 or feasible[label[v]]:
                continue
            i = at[v]
            step = 1 if label[a[(i + 1) % m]] != label[v] else -1
            j = (i + step) % m
            while label[a[j]] < 0:
                j = (j + step) % m
            if feasible[label[a[j]]] or fusion == 0 and label[a[j]] != label[v]:
                continue
            r = _find(parent, v)
            k = (i + step) % m
            while k != j:
                parent[a[k]] = r
                inside[a[k]] = True
                k = (k + step) % m
            s = _find(parent, a[j])
            parent[max(r, s)] = min(r, s)
            fused = True
        if not fused:
            break
    excess = np.zeros(m)  # per component, a's length in it less b's (twice)
    for v in range(m):
        if label[v] >= 0:
            for k in range(2):
                for x, other, sign in ((an[v, k], bn, 1.0), (bn[v, k], an, -1.0)):
                    if x != other[v, 0] and x != other[v, 1]:
                        excess[label[v]] += sign * d[v, x]
    child = np.empty(m, np.int64)
    child[0] = 0
    prev, cur = a[m - 1], 0
    for i in range(1, m):
        r = label[cur]
        nb = bn if r >= 0 and feasible[r] and excess[r] > 1e-9 else an
        cur, prev = (nb[cur, 0] if nb[cur, 0] != prev else nb[cur, 1]), cur
        child[i] = cur
    return child


@numba.njit(cache=True)
def _long_edge_cut(d, route, long_from, exclude0, exclude1):
    """A random route position p (1..m-1) whose edge (route[p-1], route[p]) is longer than
    long_from[route[p-1]], other than exclude0/1; any edge after LONG_EDGE_TRIES draws."""
    m = route.size
    while True:
        for _ in range(LONG_EDGE_TRIES):
            p = 1 + np.random.randint(0, m - 1)
            if p != exclude0 and p != exclude1 and d[route[p - 1], route[p]] > long_from[
                    route[p - 1]]:
                return p
        p = 1 + np.random.randint(0, m - 1)
        if p != exclude0 and p != exclude1:
            return p


@numba.njit(cache=True, nogil=True)
def _kicks(d, route, pos, nbr, long_from, n_kicks, seed, stall, stall_limit, best_route, state):
    """Iterated local search: double-bridge kicks, each kept when not longer, or longer by g
    with probability exp(-g / temperature) (so the search can leave a local optimum that no
    kick escapes downhill); best_route keeps the shortest route, which the search goes back
    to after each RESET kicks in a row without a new best. state: the best and current
    lengths (updated) and the temperature.

    Runs n_kicks kicks or until `stall_limit` kicks in a row (counting the `stall` carried in)
    have not shortened the best route. Each kick is re-optimised around its eight touched
    nodes only; its length change is summed move by move and a rejected kick is undone over
    the positions it changed, so a kick costs no O(N) pass (besides a new best's copy).
    Returns (kicks run, stall count)."""
    np.random.seed(seed)
    m = route.size
    seg = min(KICK_SEGMENT, (m - 2) // 3)
    if seg < 1:
        return 0, stall
    queued = np.zeros(m, np.bool_)
    best, cur, temperature = state[0], state[1], state[2]
    saved = route.copy()
    span = np.empty(2, np.int64)
    gain = np.empty(1)
    kicked = np.empty(8, np.int64)
    buf = np.empty(m * 8 + 16, np.int64)
    block = np.empty(m, np.int64)
    done = 0
    while done < n_kicks and stall < stall_limit:
        done += 1
        if np.random.random() < LONG_KICK_SHARE:
            q = np.empty(4, np.int64)
            q[0] = _long_edge_cut(d, route, long_from, -1, -1)
            q[1] = _long_edge_cut(d, route, long_from, q[0], -1)
            q[2] = _long_edge_cut(d, route, long_from, q[0], q[1])
            q[3] = _long_edge_cut(d, route, long_from, q[0], q[1])
            if q[3] == q[2]:  # the four cuts must differ
                continue
            q.sort()
            p1, p2, p3, p4 = q[0], q[1], q[2], q[3]
        else:
            l1 = 1 + np.random.randint(0, seg)
            l2 = 1 + np.random.randint(0, seg)
            l3 = 1 + np.random.randint(0, seg)
            p1 = 1 + np.random.randint(0, m - 1 - (l1 + l2 + l3))
            p2 = p1 + l1
            p3 = p2 + l2
            p4 = p3 + l3
        # a B C D y -> a D C B y: four edges changed
        a, b, c = route[p1 - 1], route[p1], route[p2 - 1]
        e, f, g = route[p2], route[p3 - 1], route[p3]
        h, y = route[p4 - 1], route[p4]
        gain[0] = (d[a, g] + d[h, e] + d[f, b] + d[c, y]
                   - d[a, b] - d[c, e] - d[f, g] - d[h, y])
        k = 0
        for i in range(p3, p4):
            block[k] = route[i]
            k += 1
        for i in range(p2, p3):
            block[k] = route[i]
            k += 1
        for i in range(p1, p2):
            block[k] = route[i]
            k += 1
        for i in range(p1, p4):
            route[i] = block[i - p1]
            pos[route[i]] = i
        span[0] = p1
        span[1] = p4 - 1
        kicked[0], kicked[1], kicked[2] = a, b, c
        kicked[3], kicked[4], kicked[5] = e, f, g
        kicked[6], kicked[7] = h, y
        for t in kicked:
            queued[t] = True
        _local_search(d, route, pos, nbr, kicked, queued, span, gain, buf, block)
        stall += 1
        s0, s1 = span[0], span[1] + 1
        g = gain[0]
        if g <= 1e-12 * max(best, 1.0) or (temperature > 0.0 and
                                           np.random.random() < np.exp(-g / temperature)):
            cur += g
            saved[s0:s1] = route[s0:s1]
            if cur < best - 1e-9 * max(best, 1.0):
                best = cur
                best_route[:] = route
                stall = 0
        else:
            route[s0:s1] = saved[s0:s1]
            for i in range(s0, s1):
                pos[route[i]] = i
        if stall % RESET == 0 and cur > best:
            route[:] = best_route
            saved[:] = best_route
            for i in range(m):
                pos[route[i]] = i
            cur = best
    state[0], state[1] = best, cur
    return done, stall


@numba.njit(cache=True, nogil=True)
def _alpha_nearest(d, pi, k):
    """Per node i < m = pi.size, the k nodes of least alpha-nearness (ties by distance), under
    the weights w(i, j) = d(i, j) + pi[i] + pi[j]: w(i, j) minus the longest edge on the
    minimum-spanning-tree path from i to j, so 0 on tree edges. Prim's tree (O(m^2)), then
    one walk of the tree from every node."""
    m = pi.size
    in_tree = np.zeros(m, np.bool_)
    key = np.full(m, np.inf)
    link = np.full(m, -1, np.int64)
    key[0] = 0.0
    for _ in range(m):
        u = -1
        for v in range(m):
            if not in_tree[v] and (u < 0 or key[v] < key[u]):
                u = v
        in_tree[u] = True
        for v in range(m):
            if not in_tree[v] and d[u, v] + pi[u] + pi[v] < key[v]:
                key[v] = d[u, v] + pi[u] + pi[v]
                link[v] = u
    # tree adjacency, compressed rows
    degree = np.zeros(m + 1, np.int64)
    for v in range(1, m):
        degree[v + 1] += 1
        degree[link[v] + 1] += 1
    start = np.cumsum(degree)
    fill = start[:m].copy()
    adj = np.empty(2 * (m - 1), np.int64)
    weight = np.empty(2 * (m - 1))
    for v in range(1, m):
        for x, y in ((v, link[v]), (link[v], v)):
            adj[fill[x]] = y
            weight[fill[x]] = d[x, y] + pi[x] + pi[y]
            fill[x] += 1
    out = np.empty((m, k), np.int64)
    best_a = np.empty(k)
    best_d = np.empty(k)
    longest = np.empty(m)
    came = np.empty(m, np.int64)
    stack = np.empty(m, np.int64)
    for i in range(m):
        longest[i] = 0.0
        came[i] = -1
        stack[0] = i
        top = 1
        while top:
            top -= 1
            u = stack[top]
            for e in range(start[u], start[u + 1]):
                v = adj[e]
                if v != came[u]:
                    came[v] = u
                    longest[v] = max(longest[u], weight[e])
                    stack[top] = v
                    top += 1
        filled = 0
        for j in range(m):
            if j == i:
                continue
            dij = d[i, j] + pi[i] + pi[j]
            a = dij - longest[j]
            if filled == k and (a > best_a[k - 1] or (a == best_a[k - 1]
                                                      and dij >= best_d[k - 1])):
                continue
            slot = filled if filled < k else k - 1
            while slot > 0 and (best_a[slot - 1] > a or (best_a[slot - 1] == a
                                                         and best_d[slot - 1] > dij)):
                best_a[slot] = best_a[slot - 1]
                best_d[slot] = best_d[slot - 1]
                out[i, slot] = out[i, slot - 1]
                slot -= 1
            best_a[slot] = a
            best_d[slot] = dij
            out[i, slot] = j
            filled = min(filled + 1, k)
    return out


@numba.njit(cache=True)
def _sparse_graph(d, m, k):
    """The graph of the subgradient's 1-trees on nodes 0..m-1: the union of every node's k
    nearest and the minimum spanning tree of nodes 1..m-1 (which keeps them connected
    without node 0), as compressed rows (start, adj)."""
    near = np.empty((m, k), np.int64)
    nd = np.empty(k)
    for i in range(m):
        filled = 0
        for j in range(m):
            if j == i:
                continue
            x = d[i, j]
            if filled == k and x >= nd[k - 1]:
                continue
            slot = filled if filled < k else k - 1
            while slot > 0 and nd[slot - 1] > x:
                nd[slot] = nd[slot - 1]
                near[i, slot] = near[i, slot - 1]
                slot -= 1
            nd[slot] = x
            near[i, slot] = j
            filled = min(filled + 1, k)
    in_tree = np.zeros(m, np.bool_)
    in_tree[0] = True
    key = np.full(m, np.inf)
    link = np.full(m, -1, np.int64)
    key[1] = 0.0
    for _ in range(m - 1):
        u = -1
        for v in range(m):
            if not in_tree[v] and (u < 0 or key[v] < key[u]):
                u = v
        in_tree[u] = True
        for v in range(m):
            if not in_tree[v] and d[u, v] < key[v]:
                key[v] = d[u, v]
                link[v] = u
    count = np.zeros(m + 1, np.int64)
    for i in range(m):
        for j in near[i]:
            count[i + 1] += 1
            count[j + 1] += 1
    for v in range(2, m):
        count[v + 1] += 1
        count[link[v] + 1] += 1
    start = np.cumsum(count)
    fill = start[:m].copy()
    adj = np.empty(start[m], np.int64)
    for i in range(m):
        for j in near[i]:
            adj[fill[i]] = j
            fill[i] += 1
            adj[fill[j]] = i
            fill[j] += 1
    for v in range(2, m):
        u = link[v]
        adj[fill[v]] = u
        fill[v] += 1
        adj[fill[u]] = v
        fill[u] += 1
    return start, adj


@numba.njit(cache=True, inline='always')
def _heap_put(heap_node, heap_key, where, i, node, node_key):
    """Puts `node` with `node_key` at heap slot i, and records where it is."""
    heap_node[i] = node
    heap_key[i] = node_key
    where[node] = i


@numba.njit(cache=True)
def _one_tree(d, start, adj, pi, degree, heap_node, heap_key, where, key, in_tree):
    """Minimum 1-tree under d(i, j) + pi[i] + pi[j]: Prim's spanning tree of nodes 1..m-1 on
    the graph (start, adj), with a binary heap, and node 0's two shortest edges (as many
    edges as a tour, so its length less 2 sum(pi) is at most any tour's length); fills degree
    (of each node), returns the 1-tree's length. The other arrays are workspaces of pi.size."""
    m = pi.size
    key[:] = np.inf
    in_tree[:] = False
    in_tree[0] = True
    where[:] = -1
    degree[:] = 0
    link = np.full(m, -1, np.int64)
    size = 1
    _heap_put(heap_node, heap_key, where, 0, 1, 0.0)
    key[1] = 0.0
    total = 0.0
    while size:
        u = heap_node[0]
        total += heap_key[0]
        in_tree[u] = True
        where[u] = -1
        size -= 1
        if size:
            # sift the last entry down from the root
            xn = heap_node[size]
            xk = heap_key[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and heap_key[c + 1] < heap_key[c]:
                    c += 1
                if heap_key[c] >= xk:
                    break
                _heap_put(heap_node, heap_key, where, i, heap_node[c], heap_key[c])
                i = c
            _heap_put(heap_node, heap_key, where, i, xn, xk)
        if link[u] >= 0:
            degree[u] += 1
            degree[link[u]] += 1
        pu = pi[u]
        for e in range(start[u], start[u + 1]):
            v = adj[e]
            if in_tree[v]:
                continue
            w = d[u, v] + pu + pi[v]
            if w < key[v]:
                key[v] = w
                link[v] = u
                i = where[v]
                if i < 0:
                    i = size
                    size += 1
                # sift up
                while i > 0:
                    par = (i - 1) // 2
                    if heap_key[par] <= w:
                        break
                    _heap_put(heap_node, heap_key, where, i, heap_node[par], heap_key[par])
                    i = par
                _heap_put(heap_node, heap_key, where, i, v, w)
    first = second = -1
    for v in range(1, m):
        w = d[0, v] + pi[0] + pi[v]
        if first < 0 or w < d[0, first] + pi[0] + pi[first]:
            second = first
            first = v
        elif second < 0 or w < d[0, second] + pi[0] + pi[second]:
            second = v
    degree[0] = 2
    degree[first] += 1
    degree[second] += 1
    return total + 2.0 * pi[0] + d[0, first] + pi[first] + d[0, second] + pi[second]


@numba.njit(cache=True, nogil=True)
def _pi_values(d, m, upper):
    """Node penalties pi for nodes 0..m-1 by subgradient ascent (Held and Karp) on the lower
    bound w(pi) = (1-tree under d(i, j) + pi[i] + pi[j], `_one_tree`) - 2 sum(pi), which is at
    most any tour's length: pi grows on nodes of degree above 2 and shrinks on leaves, so the
    1-tree comes closer to a tour. Polyak steps lam (upper - w) / |v|^2 towards `upper`, an
    upper bound (a tour's length), lam halved after PI_PATIENCE rounds without a better bound;
    the direction v is 0.7 (degree - 2) + 0.3 the last one; PI_ROUNDS rounds on the sparse
    graph of every node's PI_GRAPH nearest. Returns (the pi of the best bound, that bound)."""
    start, adj = _sparse_graph(d, m, min(PI_GRAPH, m - 1))
    pi = np.zeros(m)
    best_pi = pi.copy()
    degree = np.empty(m, np.int64)
    heap_node = np.empty(m, np.int64)
    heap_key = np.empty(m)
    where = np.empty(m, np.int64)
    key = np.empty(m)
    in_tree = np.empty(m, np.bool_)
    last = np.zeros(m)
    best_w = -np.inf
    lam = 1.0
    since = 0
    for _ in range(PI_ROUNDS):
        w = _one_tree(d, start, adj, pi, degree, heap_node, heap_key, where, key,
                      in_tree) - 2.0 * pi.sum()
        if w > best_w + 1e-9 * abs(w):
            best_w = w
            best_pi[:] = pi
            since = 0
        else:
            since += 1
            if since >= PI_PATIENCE:
                lam *= 0.5
                since = 0
        norm = 0.0
        for i in range(m):
            v = 0.7 * (degree[i] - 2) + 0.3 * last[i]
            norm += v * v
        if norm == 0.0 or upper <= w:
            break
        t = lam * (upper - w) / norm
        for i in range(m):
            v = 0.7 * (degree[i] - 2) + 0.3 * last[i]
            pi[i] += t * v
            last[i] = v
    return best_pi, best_w


def _candidates(d: np.ndarray, route: np.ndarray) -> np.ndarray:
    """Per node, by increasing distance: its CANDIDATES alpha-nearest among home and the
    targets and END; END has home's list and home. alpha is taken under the subgradient's pi
    (`_pi_values`, towards the length of `route` closed at home), which make the tree more
    like a tour; it keeps the tree's links between clusters. It is taken without END, which
    is as near to every node on an open path and would make the tree a star."""
    m = d.shape[0]
    pi, _ = _pi_values(d, m - 1, _cost(d, route[:-1]) + d[route[-2], 0])
    near = _alpha_nearest(d, pi, min(CANDIDATES, m - 2))
    lists = np.empty((m, near.shape[1] + 1), np.int64)
    lists[:m - 1, :-1] = near
    lists[:m - 1, -1] = m - 1
    lists[m - 1, :-1] = near[0]
    lists[m - 1, -1] = 0
    rows = np.arange(m)[:, None]
    order = np.argsort(d[rows, lists], axis=1, kind='stable')
    return np.ascontiguousarray(lists[rows, order])


@dataclass
class _Walk:
    """One walk of the iterated local search: its route and positions, its best route, its
    state for `_kicks` (best length, current length, temperature), its kick seed, its kicks so
    far and its kicks since the best route last got shorter."""

    route: np.ndarray
    pos: np.ndarray
    best: np.ndarray
    state: np.ndarray
    seed: int
    done: int = 0
    stall: int = 0


def _ils(dist: np.ndarray, closed: bool, time_budget_s: float, n_kicks: int,
         stall_limit: int, offset: float, seed: int) -> tuple[tuple[int, ...], bool]:
    deadline = time.perf_counter() + CAP_FACTOR * time_budget_s
    d = _extended(dist, closed)
    route = _nearest_neighbour(d)
    nbr = _candidates(d, route)
    # an edge is long when longer than the way from its first node to its candidate number
    # LONG_EDGE_RANK (0-based)
    long_from = d[np.arange(d.shape[0]), nbr[:, min(LONG_EDGE_RANK, nbr.shape[1] - 1)]]
    pos = np.empty_like(route)
    pos[route] = np.arange(route.size)
    # the first local search again from every node until a pass finds nothing: a pass leaves
    # moves at nodes whose neighbours changed, and one of them can open a long cascade (d1655:
    # 4.1 % over the optimum after one pass, 2.5 % after two)
    queued, span, gain = np.empty(route.size, np.bool_), np.zeros(2, np.int64), np.full(1, -1.0)
    ring, seg = np.empty(route.size * 8 + 16, np.int64), np.empty(route.size, np.int64)
    while gain[0] < 0:
        gain[0] = 0.0
        queued[:] = True
        _local_search(d, route, pos, nbr, route.copy(), queued, span, gain, ring, seg)
    edges = d[route[:-1], route[1:]]
    length = _cost(d, route)
    # best length, current length, temperature
    state = np.array([length, length,
                      TEMPERATURE * np.median(edges[edges > 0] - offset) if edges.any() else 0.0])
    walks = [_Walk(route.copy(), pos.copy(), route.copy(), state.copy(), WALKS * seed + w)
             for w in range(WALKS)]

    def kick(walk):
        ran, walk.stall = _kicks(d, walk.route, walk.pos, nbr, long_from,
                                 min(KICKS_PER_CALL, n_kicks - walk.done),
                                 (1 + walk.done + 1_000_003 * walk.seed) % 2 ** 32, walk.stall,
                                 stall_limit, walk.best, walk.state)
        walk.done = walk.done + ran if ran else n_kicks  # no kick fits a route this short

    capped = False
    with ThreadPoolExecutor(WALKS) as pool:
        while live := [w for w in walks if w.done < n_kicks and w.stall < stall_limit]:
            if time.perf_counter() > deadline:
                capped = True
                break
            list(pool.map(kick, live))
            _recombine(d, walks)
    best = min(walks, key=lambda w: w.state[0]).best  # the first walk on a tie
    n = dist.shape[0] - 1
    return tuple(int(v) - 1 for v in best[1:n + 1]), capped


def _recombine(d: np.ndarray, walks: list[_Walk]) -> None:
    """Recombines the walks' best routes, the shortest first; a child shorter than all of them
    becomes every walk's best (a walk goes back to its best at its next reset)."""
    ranked = sorted(walks, key=lambda w: w.state[0])
    child = ranked[0].best
    for walk in ranked[1:]:
        child = _partition_crossover(d, child, walk.best)
    length = _cost(d, child)
    if length < ranked[0].state[0] - 1e-9 * max(length, 1.0):
        for walk in walks:
            walk.best[:] = child
            walk.state[0] = length


def _fast_tsp(dist: np.ndarray, closed: bool, time_budget_s: float) -> tuple[int, ...]:
    import fast_tsp

    n1 = dist.shape[0]
    if closed:
        work = dist
    else:
        # A dummy node next to home (0 to home, more than any edge to the rest) turns the
        # open path from home into a tour; the solver needs integer uint16 distances.
        big = 2.0 * dist.max() + 1.0
        work = np.full((n1 + 1, n1 + 1), big)
        work[:n1, :n1] = dist
        work[n1, 0] = work[0, n1] = 0.0
        work[n1, n1] = 0.0
    scale = 60000.0 / max(work.max(), 1e-12)
    tour = fast_tsp.find_tour(np.rint(work * scale).astype(int).tolist(),
                              duration_seconds=max(time_budget_s, 0.01))
    k = tour.index(0)
    tour = tour[k:] + tour[:k]
    if not closed:
        if tour[-1] != n1:
            tour = [0] + tour[1:][::-1]
        if tour[-1] != n1:
            raise PlanningError(PlanningCode.UNKNOWN, 'fast_tsp separated home from its dummy')
        tour = tour[:-1]
    return tuple(int(v) - 1 for v in tour[1:])


def brute_force(dist, closed: bool) -> tuple[tuple[int, ...], float]:
    """Optimal order by enumeration (for tests and references, N <= 9)."""
    from itertools import permutations

    dist = _check_matrix(dist)
    n = dist.shape[0] - 1
    best, best_order = math.inf, ()
    for perm in permutations(range(n)):
        cost = route_cost(dist, perm, closed)
        if cost < best - 1e-12:
            best, best_order = cost, perm
    return best_order, best
