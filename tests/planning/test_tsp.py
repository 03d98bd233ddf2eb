"""TSP orders against brute force, determinism, bad input."""

from pathlib import Path

import numpy as np
import pytest
from scipy.sparse.csgraph import minimum_spanning_tree

from vlpa_planning import tsp, tsplib
from vlpa_planning.errors import PlanningCode, PlanningError


def _euclid(points):
    return np.sqrt(((points[:, None] - points[None]) ** 2).sum(-1))


@pytest.mark.parametrize('seed', range(8))
@pytest.mark.parametrize('closed', [True, False])
def test_small_tours_equal_brute_force(seed, closed):
    rng = np.random.default_rng(seed)
    n = 3 + seed % 6
    d = _euclid(rng.random((n + 1, 2)) * 500)
    if seed % 2:
        # a non-Euclidean (obstacle-like) metric: shortest paths of a random graph
        w = d * (1 + 2 * rng.random(d.shape))
        w = np.minimum(w, w.T)
        for k in range(n + 1):
            w = np.minimum(w, w[:, [k]] + w[[k], :])
        d = w
    _, best = tsp.brute_force(d, closed)
    for method in ('exact', 'ils', 'fast_tsp'):
        result = tsp.solve(d, closed, method, time_budget_s=0.02)
        assert sorted(result.order) == list(range(n))
        assert result.cost == pytest.approx(best, rel=1e-9), method
        assert result.cost == pytest.approx(tsp.route_cost(d, result.order, closed))


@pytest.mark.parametrize('closed', [True, False])
def test_ils_is_deterministic_and_close_to_reference(closed):
    rng = np.random.default_rng(42)
    d = _euclid(rng.random((61, 2)) * 600)
    a = tsp.solve(d, closed, 'ils', time_budget_s=10.0)
    b = tsp.solve(d, closed, 'ils', time_budget_s=10.0)
    assert a.order == b.order and not a.capped
    reference = tsp.solve(d, closed, 'fast_tsp', time_budget_s=0.5)
    assert a.cost <= reference.cost * 1.02


def test_auto_uses_exact_for_small_n_and_open_is_not_longer():
    rng = np.random.default_rng(3)
    d = _euclid(rng.random((tsp.EXACT_MAX_TARGETS + 1, 2)))
    closed = tsp.solve(d, True)
    opened = tsp.solve(d, False)
    assert closed.method == 'exact' and closed.optimal
    assert opened.cost <= closed.cost


def test_trivial_sizes():
    assert tsp.solve(np.zeros((1, 1)), True).order == ()
    d = np.array([[0.0, 3.0], [3.0, 0.0]])
    assert tsp.solve(d, True).cost == 6.0 and tsp.solve(d, False).cost == 3.0


@pytest.mark.parametrize('bad', [np.zeros((2, 3)), np.array([[0, 1], [2, 0]]),
                                 np.array([[0, -1], [-1, 0]]),
                                 np.array([[0, np.inf], [np.inf, 0]])])
def test_bad_matrices_are_rejected(bad):
    with pytest.raises(PlanningError) as err:
        tsp.solve(bad, True)
    assert err.value.code == PlanningCode.INVALID_INPUT


def test_unknown_method_is_rejected():
    with pytest.raises(PlanningError):
        tsp.solve(np.zeros((3, 3)), True, method='magic')


def _alpha_by_tree_walks(d):
    """alpha(i, j) = d(i, j) - the longest edge on the path from i to j in scipy's minimum
    spanning tree, by a walk of the tree from every node (d > 0 off the diagonal)."""
    tree = minimum_spanning_tree(d).toarray()
    tree = np.maximum(tree, tree.T)
    m = len(d)
    longest = np.zeros((m, m))
    for i in range(m):
        stack, seen = [i], {i}
        while stack:
            u = stack.pop()
            for v in np.flatnonzero(tree[u]):
                if v not in seen:
                    seen.add(v)
                    longest[i, v] = max(longest[i, u], tree[u, v])
                    stack.append(v)
    return d - longest, tree


@pytest.mark.parametrize('closed', [True, False])
def test_candidates_are_the_alpha_nearest_and_end(closed):
    rng = np.random.default_rng(5)
    # two far clusters: the one link between them is a tree edge, so alpha 0
    pts = np.vstack((rng.random((40, 2)), rng.random((40, 2)) + 50.0))
    d = tsp._extended(_euclid(pts), closed)
    end = len(d) - 1
    route = tsp._nearest_neighbour(d)
    nbr = tsp._candidates(d, route)
    pi, _ = tsp._pi_values(d, end, tsp._cost(d, route[:-1]) + d[route[-2], 0])
    # alpha does not change when every edge gains the same: keep them positive for scipy
    w = d[:end, :end] + pi[:, None] + pi[None, :]
    w = w - w.min() + 1.0
    np.fill_diagonal(w, 0.0)
    alpha, tree = _alpha_by_tree_walks(w)
    for i in range(len(d)):
        row = list(nbr[i])
        assert [d[i, c] for c in row] == sorted(d[i, c] for c in row)
        assert len(set(row)) == len(row) == tsp.CANDIDATES + 1 and i not in row
        if i == end:
            assert set(row) == set(nbr[0]) - {end} | {0}
            continue
        assert end in row
        by_alpha = np.argsort(alpha[i] + np.where(np.arange(end) == i, np.inf, 0.0))
        assert set(row) - {end} == set(by_alpha[:tsp.CANDIDATES])
        assert set(np.flatnonzero(tree[i])) <= set(row)
    cross = [(i, c) for i in range(80) for c in nbr[i] if c < 80 and (i < 40) != (c < 40)]
    assert cross, 'the link between the clusters must be a candidate'


def test_pi_values_raise_the_tree_bound_but_not_above_a_tour():
    rng = np.random.default_rng(8)
    for n, tour in ((9, None), (200, 'ils')):
        d = _euclid(rng.random((n, 2)) * 100)
        shortest = tsp.brute_force(d, True)[1] if tour is None else tsp.solve(
            d, True, tour, time_budget_s=1.0).cost
        # the solver's upper bound is a nearest-neighbour tour, about this much longer
        pi, bound = tsp._pi_values(d, n, 1.25 * shortest)
        w = d + pi[:, None] + pi[None, :] + 1000.0
        np.fill_diagonal(w, 0.0)
        one_tree = minimum_spanning_tree(w[1:, 1:]).sum() + np.sort(w[0, 1:])[:2].sum()
        held_karp = one_tree - 1000.0 * n - 2 * pi.sum()
        # the 1-tree on the sparse graph (every node's PI_GRAPH nearest) is the minimum one
        # when the graph is complete, else no shorter and close
        assert bound == pytest.approx(held_karp, rel=1e-9 if n <= tsp.PI_GRAPH else 1e-2)
        assert bound >= held_karp - 1e-9
        assert held_karp <= shortest + 1e-9
        assert held_karp > 1.05 * minimum_spanning_tree(d).sum() and held_karp > 0.97 * shortest


@pytest.mark.parametrize('closed', [True, False])
def test_ils_route_cost_matches_its_order_after_many_kicks(closed):
    rng = np.random.default_rng(11)
    d = _euclid(rng.random((401, 2)) * 600)
    a = tsp.solve(d, closed, 'ils', time_budget_s=30.0, kicks=3000, stall_kicks=10 ** 6)
    few = tsp.solve(d, closed, 'ils', time_budget_s=30.0, kicks=10, stall_kicks=10 ** 6)
    assert sorted(a.order) == list(range(400)) and not a.capped
    assert a.cost == pytest.approx(tsp.route_cost(d, a.order, closed))
    assert a.cost < few.cost
    assert a == tsp.solve(d, closed, 'ils', time_budget_s=30.0, kicks=3000, stall_kicks=10 ** 6)


def _path_cost(d, route):
    return float(sum(d[a, b] for a, b in zip(route, route[1:])))


def _moves_from_every_node(seed, trials, n, move):
    """Runs move(d, route, pos, nbr, a, span, gain) -> out from every node a of `trials` random
    routes of n targets (closed and open in turn), checks what every move keeps (a route with
    both ends fixed and its positions; nothing changed when out[0] < 0, else shorter by the
    length in gain and unchanged outside span) and yields (before, route, out) of each move
    made."""
    rng = np.random.default_rng(seed)
    for trial in range(trials):
        pts = rng.random((n + 1, 2)) * 100
        d = tsp._extended(_euclid(pts), trial % 2 == 0)
        route = np.array([0, *rng.permutation(np.arange(1, n + 1)), n + 1], np.int64)
        pos = np.empty_like(route)
        pos[route] = np.arange(route.size)
        nbr = tsp._candidates(d, route)
        for a in route:
            before = route.copy()
            gain, span = np.zeros(1), np.array([route.size, -1], np.int64)
            out = move(d, route, pos, nbr, a, span, gain)
            assert np.array_equal(pos[route], np.arange(route.size))
            assert route[0] == 0 and route[-1] == n + 1 and sorted(route) == list(range(n + 2))
            if out[0] < 0:
                assert np.array_equal(route, before) and gain[0] == 0.0
                continue
            assert gain[0] < 0
            assert _path_cost(d, route.tolist()) == pytest.approx(
                _path_cost(d, before.tolist()) + gain[0], abs=1e-9)
            assert np.array_equal(route[:span[0]], before[:span[0]])
            assert np.array_equal(route[span[1] + 1:], before[span[1] + 1:])
            yield before, route, out


def _lk(d, route, pos, nbr, a, span, gain):
    out = np.empty(2 * tsp.LK_DEPTH + 2, np.int64)
    tsp._try_lk(d, route, pos, nbr, a, span, gain, out, np.empty(2 * tsp.LK_DEPTH, np.int64),
                np.empty(2 * tsp.LK_DEPTH, np.int64), np.empty(nbr.shape[1], np.int64))
    return out


def test_lk_changes_routes_by_the_length_it_reports():
    deep = 0
    for before, route, out in _moves_from_every_node(9, 200, 14, _lk):
        old, new = set(_edges(before.tolist())), set(_edges(route.tolist()))
        ends = {v for e in old ^ new for v in e}
        # the local search re-examines every node whose links changed
        assert ends <= set(out[out >= 0].tolist())
        kept = int((out >= 0).sum())
        assert np.all(out[:kept] >= 0) and np.all(out[kept:] < 0)
        deep += len(old - new) > 2
    assert deep > 0, 'some kept chains must be deeper than one 2-opt move'


def _edges(route):
    return sorted(tuple(sorted(e)) for e in zip(route, route[1:]))


TSPLIB_P654 = Path(__file__).resolve().parents[2].parent / 'shared' / 'benchmark' / 'tsplib' / \
    'p654.tsp'


@pytest.mark.skipif(not TSPLIB_P654.is_file(), reason='no shared TSPLIB set')
def test_kicks_never_lengthen_the_best_route_on_clustered_targets():
    # p654: few long edges between clusters, so the long-edge kicks often draw a cut twice
    d = tsp._extended(tsplib.read(TSPLIB_P654).distances(), True)
    route = tsp._nearest_neighbour(d)
    nbr = tsp._candidates(d, route)
    long_from = d[np.arange(len(d)), nbr[:, tsp.LONG_EDGE_RANK]]
    pos = np.empty_like(route)
    pos[route] = np.arange(len(d))
    best = route.copy()
    state = np.array([tsp._cost(d, route), tsp._cost(d, route), 2.0])
    cost, stall, uphill = state[0], 0, 0
    for block in range(200):
        _, stall = tsp._kicks(d, route, pos, nbr, long_from, tsp.KICKS_PER_CALL,
                              1 + block * tsp.KICKS_PER_CALL, stall, 10 ** 9, best, state)
        assert np.array_equal(pos[route], np.arange(len(d)))
        assert tsp._cost(d, best) == pytest.approx(state[0]) and state[0] <= cost, block
        assert tsp._cost(d, route) == pytest.approx(state[1]) and state[1] >= state[0]
        cost = state[0]
        uphill += state[1] > state[0]
    assert sorted(route) == list(range(len(d))) and sorted(best) == list(range(len(d)))
    assert uphill > 0, 'some kicks must have been kept longer'


def test_a_fixed_end_path_by_ils_is_as_short_as_by_fast_tsp():
    rng = np.random.default_rng(12)
    d = _euclid(rng.random((152, 2)) * 1000)
    ils = tsp.solve_fixed_end(d, 'ils', 0.3)
    reference = tsp.solve_fixed_end(d, 'fast_tsp', 0.5)
    assert sorted(ils.order) == list(range(150))
    assert ils.cost <= 1.01 * reference.cost


def _or3opt(d, route, pos, nbr, a, span, gain):
    out = np.empty(6, np.int64)
    tsp._try_or3opt(d, route, pos, nbr, a, span, gain, out, np.empty(route.size, np.int64))
    return out


def test_three_opt_segment_moves_change_routes_by_the_length_they_report():
    kinds = set()
    for before, route, out in _moves_from_every_node(11, 300, 13, _or3opt):
        old, new = set(_edges(before.tolist())), set(_edges(route.tolist()))
        t1, t2, t3, t4, t5, t6 = out.tolist()
        cut = {tuple(sorted(e)) for e in ((t1, t2), (t3, t4), (t5, t6))}
        put = {tuple(sorted(e)) for e in ((t2, t3), (t4, t5), (t6, t1))}
        # (t2, t3) may be a route edge already: then the move is a 2-opt one
        assert old - new == cut - put and new - old == put - cut
        assert len(cut - put) >= 2
        at = np.empty_like(before)
        at[before] = np.arange(before.size)
        way = at[t2] - at[t1]
        kinds.add(((at[t3] - at[t2]) * way > 0, (at[t6] - at[t5]) * way > 0))
    assert len(kinds) == 4, 'each kind of move: t3 ahead or behind, t6 after or before t5'


def _cycle_edges(route):
    return {tuple(sorted(e)) for e in zip(route, [*route[1:], route[0]])}


def _circle_route_with_reversals(n, spans):
    """Home, n targets on a circle in order, END (open: the optimum), with route[i..j]
    reversed for each (i, j) of spans."""
    route = np.arange(n + 2)
    for i, j in spans:
        route[i:j + 1] = route[i:j + 1][::-1].copy()
    return route


def test_partition_crossover_takes_the_shorter_part_from_each_parent():
    # each parent has one detour (a reversed stretch of the circle) where the other has the
    # optimum: the child has neither; a detour is a component whose two routes pair its ends
    # differently until it is fused with the shared path between its ends
    n = 40
    angle = 2 * np.pi * np.arange(n + 1) / (n + 1)
    d = tsp._extended(_euclid(np.c_[np.cos(angle), np.sin(angle)] * 100), False)
    a = _circle_route_with_reversals(n, [(5, 9)])
    b = _circle_route_with_reversals(n, [(25, 31)])
    child = tsp._partition_crossover(d, a, b)
    assert np.array_equal(child, np.arange(n + 2))
    assert tsp._cost(d, child) < min(tsp._cost(d, a), tsp._cost(d, b))
    assert np.array_equal(tsp._partition_crossover(d, a, a), a)


@pytest.mark.parametrize('closed', [True, False])
def test_partition_crossover_gives_one_route_of_their_edges_no_longer_than_the_first(
        closed):
    rng = np.random.default_rng(5)
    shorter = 0
    for trial in range(300):
        n = int(rng.integers(6, 60))
        d = tsp._extended(_euclid(rng.random((n + 1, 2)) * 100), closed)
        base = np.array([0, *rng.permutation(np.arange(1, n + 1)), n + 1])
        routes = []
        for _ in range(2):
            # a few random reversals of the same route: parents that share most edges
            route = base.copy()
            for _ in range(int(rng.integers(1, 6))):
                i, j = sorted(rng.integers(1, n + 1, size=2))
                route[i:j + 1] = route[i:j + 1][::-1].copy()
            routes.append(route)
        if trial % 3 == 0:  # and unrelated ones
            routes[1] = np.array([0, *rng.permutation(np.arange(1, n + 1)), n + 1])
        a, b = sorted(routes, key=lambda r: tsp._cost(d, r))  # the shorter first
        child = tsp._partition_crossover(d, a, b)
        assert child[0] == 0 and child[-1] == n + 1 and sorted(child) == list(range(n + 2))
        assert _cycle_edges(child.tolist()) <= _cycle_edges(a.tolist()) | _cycle_edges(
            b.tolist())
        length = tsp._cost(d, child)
        assert length <= tsp._cost(d, a) + 1e-9
        shorter += length < tsp._cost(d, a) - 1e-9
    assert shorter > 15, 'some children (28 of 300) must be shorter than both parents'
