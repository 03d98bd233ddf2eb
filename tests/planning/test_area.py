"""Sparse obstacle-aware distances for many targets: the same tours as the dense matrix, exact
path lengths where searched, collision-free legs, and work that does not grow as N x cells."""

import math

import numpy as np
import pytest

from vlpa_planning import planner, sorties
from vlpa_planning.astar import GridSearch
from vlpa_planning.errors import PlanningCode
from vlpa_planning.grid import ObstacleGrid

from test_search import assert_collision_free

MPP = (1.5, 1.47)


def _lakes(size, seed, share=0.12):
    """Blobs of overlapping discs over about `share` of a size x size px map."""
    rng = np.random.default_rng(seed)
    discs, area = [], 0.0
    while area < share * size * size:
        cx, cy = rng.random(2) * size
        r = size / rng.uniform(12, 40)
        for _ in range(4):
            discs.append((cx + rng.normal(0, r / 2), cy + rng.normal(0, r / 2), r * 0.7))
        area += math.pi * r * r
    return discs


def _scene(size, n, seed, tiles=1):
    """A lake grid and n free targets reachable from home; tiles > 1 repeats the same tile
    tiles x tiles times (obstacles and targets) to make a larger map of the same density."""
    discs, home = _lakes(size, seed), (size * 0.1, size * 0.1)
    tile = ObstacleGrid.from_obstacles(size, size, 5.0, discs=discs)
    search = GridSearch(tile)
    rng = np.random.default_rng(seed + 1)
    pts = []
    while len(pts) < n:
        p = tuple(rng.random(2) * size)
        if search.components_of([p])[0] == search.components_of([home])[0]:
            pts.append(p)
    shifts = [(i * size, j * size) for i in range(tiles) for j in range(tiles)]
    grid = ObstacleGrid.from_obstacles(size * tiles, size * tiles, 5.0, discs=[
        (x + dx, y + dy, r) for dx, dy in shifts for x, y, r in discs], metres_per_px=MPP)
    return grid, home, [(x + dx, y + dy) for dx, dy in shifts for x, y in pts]


@pytest.fixture(scope='module')
def lakes_300():
    grid, home, pts = _scene(1024, 300, 5)
    assert len(pts) * grid.occupied.size > planner.DENSE_MAX_WORK
    return grid, home, pts


def test_sparse_tour_is_as_short_as_dense_and_collision_free(lakes_300):
    grid, home, pts = lakes_300
    dense = planner.plan_route(home, pts, grid, True, time_budget_s=30.0, neighbours=None)
    sparse = planner.plan_route(home, pts, grid, True, time_budget_s=30.0)
    assert dense.code == sparse.code == PlanningCode.SUCCESS
    assert sorted(sparse.order) == list(range(len(pts)))
    assert sparse.total_length == pytest.approx(dense.total_length, rel=0.01)
    for leg in sparse.legs:
        assert_collision_free(grid, leg)


def test_order_leg_lengths_are_path_lengths_not_lower_bounds(lakes_300):
    grid, home, pts = lakes_300
    order = planner.order_targets(home, pts, grid, True)
    visit = [order.targets_px[i] for i in order.order]
    refined = planner.refine_route(home, visit, grid, True)
    # estimate and flown length differ only by the search tree's ties
    assert order.total_length == pytest.approx(refined.total_length, rel=0.005)
    stops = [home] + visit + [home]
    straight = [grid.ground_distance(a, b) for a, b in zip(stops, stops[1:])]
    assert all(est >= s - 1e-6 for est, s in zip(order.leg_lengths, straight))
    assert any(est > s * 1.05 for est, s in zip(order.leg_lengths, straight))


def test_neighbour_lengths_match_the_dense_matrix(lakes_300):
    grid, home, pts = lakes_300
    points = [home] + pts[:120]
    # least-cost cell paths tie: A* and Dijkstra may take different ones, whose polylines
    # from the true end points differ by up to a cell diagonal at either end (shortened: a
    # few per cent more, in the dense matrix as much)
    pairs, lengths = GridSearch(grid).neighbour_distances(points, 12, smooth=False)
    dense = GridSearch(grid).distance_matrix(points, smooth=False)
    assert len(pairs) <= 12 * len(points)
    assert (pairs[:, 0] < pairs[:, 1]).all()
    np.testing.assert_allclose(lengths, dense[pairs[:, 0], pairs[:, 1]], rtol=0,
                               atol=2 * grid.step_lengths()[2])
    pairs_s, shortened = GridSearch(grid).neighbour_distances(points, 12)
    straight = [grid.ground_distance(points[i], points[j]) for i, j in pairs]
    assert (pairs_s == pairs).all()
    assert (shortened <= lengths + 1e-6).all() and (shortened >= np.array(straight) - 1e-6).all()


def test_a_detour_past_the_search_bound_is_still_exact():
    """A wall with one gap far away: the neighbours across it are searched past the bound."""
    occ = np.zeros((80, 80), bool)
    occ[:76, 40] = True
    grid = ObstacleGrid(occ, 5.0, 400, 400, MPP)
    rng = np.random.default_rng(3)
    left = [(190 - rng.random() * 20, 10 + rng.random() * 20) for _ in range(6)]
    right = [(210 + rng.random() * 20, 10 + rng.random() * 20) for _ in range(6)]
    points = left + right
    pairs, lengths = GridSearch(grid).neighbour_distances(points, 11, smooth=False)
    dense = GridSearch(grid).distance_matrix(points, smooth=False)
    across = (pairs[:, 0] < 6) & (pairs[:, 1] >= 6)
    assert across.any()
    assert (lengths[across] > 2 * 360 * MPP[1]).all()
    np.testing.assert_allclose(lengths, dense[pairs[:, 0], pairs[:, 1]], rtol=0,
                               atol=2 * grid.step_lengths()[2])


def test_small_inputs_keep_the_dense_exact_matrix():
    grid = ObstacleGrid.from_obstacles(512, 512, 5.0, discs=[(250, 250, 60), (400, 120, 30)],
                                       metres_per_px=MPP)
    rng = np.random.default_rng(2)
    pts = [tuple(p) for p in rng.random((60, 2)) * 500 + 6 if grid.is_free(*p)][:40]
    search = planner.search_for(grid)
    assert (len(pts) + 1) * grid.occupied.size <= planner.DENSE_MAX_WORK
    dist, exact = planner.estimate_distances(search, [(51.2, 51.2)] + pts)
    assert exact.all()
    assert np.array_equal(dist, planner.distance_matrix(search, [(51.2, 51.2)] + pts))
    assert planner.order_targets((51.2, 51.2), pts, grid, True) == \
        planner.order_targets((51.2, 51.2), pts, grid, True, neighbours=None)


def test_search_work_grows_with_the_map_not_with_targets_times_cells():
    """Cells settled by the sparse searches: fixed map, 4x the targets -> not 4x the work
    (dense: one near-full-grid search per target); 4x the map and targets at the same density
    -> about 4x the work (less: the edges of the small map cost it more), not 16x."""
    def work(grid, points):
        search = GridSearch(grid)
        search.neighbour_distances(points, 12)
        return search.cells_settled

    grid, home, pts = _scene(1024, 400, 8)
    few, many = work(grid, [home] + pts[:100]), work(grid, [home] + pts)
    assert many < 2 * few
    assert many < 0.2 * len(pts) * grid.occupied.size
    small, _, tile_pts = _scene(512, 100, 9)
    big, _, big_pts = _scene(512, 100, 9, tiles=2)
    one, four = work(small, tile_pts), work(big, big_pts)
    assert 2 * one < four < 6 * one


def test_a_target_cut_off_from_home_is_named_on_the_sparse_path():
    grid, home, pts = _scene(1024, 200, 11)
    ring = ObstacleGrid.from_obstacles(
        1024, 1024, 5.0, masks=[_ring_mask(1024, (700, 700), 40, 55)], metres_per_px=MPP)
    occ = grid.occupied | ring.occupied
    grid = ObstacleGrid(occ, 5.0, 1024, 1024, MPP)
    free = [p for p in pts if grid.is_free(*p)]
    r = planner.order_targets(home, free + [(700.0, 700.0)], grid, True)
    assert len(free) * grid.occupied.size > planner.DENSE_MAX_WORK
    assert r.code == PlanningCode.NO_VALID_PATH and f'[{len(free)}]' in r.message


def _ring_mask(size, centre, r0, r1):
    ys, xs = np.mgrid[:size, :size] + 0.5
    d = np.hypot(xs - centre[0], ys - centre[1])
    return (d >= r0) & (d <= r1)


def test_sortie_distances_search_every_leg_from_home(lakes_300):
    """Home's row is searched (every flight's first and last legs); elsewhere the estimate
    keeps its lower bounds, and `chained` puts chains of searched lengths there: above the path
    searched between the two (the dense matrix's), but for the searches' own error (a grid
    path shortened by line of sight is not the shortest)."""
    grid, home, pts = lakes_300
    search = planner.search_for(grid)
    dist, exact = planner.sortie_distances(search, [home] + pts)
    dense = planner.distance_matrix(GridSearch(grid), [home] + pts)
    assert exact[0].all() and exact[:, 0].all() and not exact.all()
    np.testing.assert_allclose(dist[0], dense[0], rtol=1e-9)
    assert np.median(dist[~exact] / dense[~exact]) < 1.0
    upper = planner.chained(dist, exact)   # chains of searched lengths: mostly above the path
    np.testing.assert_array_equal(upper[exact], dist[exact])
    ratio = upper[~exact] / dense[~exact]
    assert np.median(ratio) >= 1.0 and np.quantile(ratio, 0.01) > 0.95


def test_tight_sorties_keep_their_limit_once_searched(lakes_300):
    """Flights barely longer than the farthest round trip, over lakes: a split on the lower
    bounds goes over once its legs are searched; order_sorties cuts such flights on their
    searched legs, so all are within the limit and refinement cuts none of them again."""
    grid, home, pts = lakes_300
    search = planner.search_for(grid)
    dist, exact = planner.sortie_distances(search, [home] + pts)
    limit = 1.2 * float((dist[0, 1:] + dist[1:, 0]).max())
    first = sorties.plan_sorties(dist, limit)
    for part in first.sorties:
        planner._correct_legs(search, [home] + pts, dist, exact, [0] + [t + 1 for t in part]
                              + [0], True, set())
    assert max(sorties.sortie_length(dist, np.zeros(len(pts)), p) for p in first.sorties) > limit
    order = planner.order_sorties(home, pts, grid, limit)
    assert order.code == PlanningCode.SUCCESS and len(order.sortie_starts) > 3
    ends = list(order.sortie_starts[1:]) + [len(order.order)]
    legs = iter(order.leg_lengths)
    for first, end in zip(order.sortie_starts, ends):
        assert sum(next(legs) for _ in range(end - first + 1)) <= limit
    refined = planner.refine_sorties(home, [order.targets_px[i] for i in order.order],
                                     order.sortie_starts, grid, limit, target_ids=order.order)
    assert refined.code == PlanningCode.SUCCESS
    assert list(refined.sortie_starts) == list(order.sortie_starts), 'no flight was cut again'
