"""The TSP against TSPLIB conventions: nint distances, known optima, determinism, budgets."""

import os
from pathlib import Path

import numpy as np
import pytest

from vlpa_planning import tsp, tsplib
from vlpa_planning.errors import PlanningError

# beside nano30 (tests/conftest.py: NANO30); a module import of conftest is ambiguous here
TSPLIB_DIR = Path(os.environ.get(
    'VLPA_TSPLIB_DIR', Path(__file__).resolve().parents[2].parent / 'shared' / 'benchmark'
    / 'tsplib'))


def _write_tsp(path, coords, name='tiny'):
    rows = '\n'.join(f'{k + 1} {x:.5e} {y:.5e}' for k, (x, y) in enumerate(coords))
    path.write_text(f'NAME : {name}\nTYPE : TSP\nDIMENSION : {len(coords)}\n'
                    f'EDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n{rows}\nEOF\n')
    return path


def test_euc_2d_is_the_nearest_integer_rounding_half_up():
    coords = np.array([[0.0, 0.0], [2.5, 0.0], [0.0, 2.49], [3.0, 4.0], [1.0, 1.0]])
    d = tsplib.euc_2d(coords)
    assert d[0, 1] == 3.0 and d[0, 2] == 2.0 and d[0, 3] == 5.0
    assert d[0, 4] == 1.0  # sqrt(2) = 1.414
    assert d[1, 3] == 4.0  # sqrt(0.25 + 16) = 4.03
    assert np.array_equal(d, d.T) and not d.diagonal().any()


def test_read_parses_a_node_coord_section(tmp_path):
    coords = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]
    inst = tsplib.read(_write_tsp(tmp_path / 'tri.tsp', coords, 'tri'))
    assert inst.name == 'tri' and np.array_equal(inst.coords, coords)
    assert inst.distances()[0, 2] == 14.0
    (tmp_path / 'optima.txt').write_text('tri 34\nother 7\n')
    assert tsplib.read_optima(tmp_path / 'optima.txt') == {'tri': 34.0, 'other': 7.0}


def test_read_rejects_other_edge_weight_types(tmp_path):
    path = tmp_path / 'geo.tsp'
    path.write_text('NAME : geo\nDIMENSION : 1\nEDGE_WEIGHT_TYPE : GEO\nNODE_COORD_SECTION\n'
                    '1 1.0 2.0\nEOF\n')
    with pytest.raises(ValueError):
        tsplib.read(path)


@pytest.mark.parametrize('method', ['exact', 'ils'])
def test_known_optimal_tour_of_a_lattice_is_reproduced(tmp_path, method):
    # 4 x 3 lattice, spacing 10: a tour of 12 unit steps (120) is optimal, none is shorter
    coords = [(10.0 * x, 10.0 * y) for y in range(3) for x in range(4)]
    d = tsplib.read(_write_tsp(tmp_path / 'grid12.tsp', coords)).distances()
    result = tsp.solve(d, True, method)
    assert result.cost == 120.0


@pytest.mark.parametrize('seed', range(4))
def test_ils_reaches_the_exact_optimum_on_small_nint_instances(seed):
    rng = np.random.default_rng(seed)
    d = tsplib.euc_2d(rng.random((tsp.EXACT_MAX_TARGETS + 1, 2)) * 1000)
    for closed in (True, False):
        exact = tsp.solve(d, closed, 'exact')
        assert tsp.solve(d, closed, 'ils').cost == exact.cost


@pytest.mark.parametrize('seed', range(6))
def test_open_paths_equal_brute_force_on_nint_distances(seed):
    rng = np.random.default_rng(100 + seed)
    n = 4 + seed % 5
    d = tsplib.euc_2d(rng.random((n + 1, 2)) * 300)
    order, best = tsp.brute_force(d, False)
    result = tsp.solve(d, False, 'ils', time_budget_s=0.05)
    assert result.cost == best
    assert result.cost == tsp.route_cost(d, result.order, False)
    # the open path pays no return leg
    assert best <= tsp.brute_force(d, True)[1] - min(d[0, 1:])


def _instance(n, seed):
    rng = np.random.default_rng(seed)
    pts = np.vstack((rng.random((n // 2, 2)) * 1000,
                     rng.normal(500, 60, (n - n // 2, 2))))
    return tsplib.euc_2d(pts)


@pytest.mark.parametrize('closed', [True, False])
def test_same_input_gives_the_same_tour(closed):
    d = _instance(301, 1)
    a = tsp.solve(d, closed, 'ils')
    b = tsp.solve(d, closed, 'ils')
    if a.capped or b.capped:
        pytest.skip('the wall-clock cap cut in (machine overloaded): not a work-count result')
    assert a == b


def test_each_seed_gives_its_own_reproducible_tour():
    d = _instance(301, 4)
    runs = [tsp.solve(d, True, 'ils', kicks=300, seed=s) for s in (0, 0, 1, 1)]
    if any(r.capped for r in runs):
        pytest.skip('the wall-clock cap cut in (machine overloaded): not a work-count result')
    assert runs[0] == tsp.solve(d, True, 'ils', kicks=300) and runs[0] == runs[1]
    assert runs[2] == runs[3] and runs[2].order != runs[0].order
    assert sorted(runs[2].order) == list(range(300))
    with pytest.raises(PlanningError):
        tsp.solve(d, True, 'ils', seed=-1)


def test_the_tour_is_no_longer_than_the_shorter_of_the_walks_each_alone(monkeypatch):
    """One call of kicks per walk: the walks meet only in the partition crossover after it,
    whose child can be shorter still (later, a walk goes on from such a child)."""
    d = _instance(301, 5)
    both = tsp.solve(d, True, 'ils', kicks=tsp.KICKS_PER_CALL, seed=3)
    monkeypatch.setattr(tsp, 'WALKS', 1)
    # seed 3's two walks have the walk seeds 6 and 7, which a single walk gets from seeds 6, 7
    alone = [tsp.solve(d, True, 'ils', kicks=tsp.KICKS_PER_CALL, seed=s) for s in (6, 7)]
    if any(r.capped for r in (both, *alone)):
        pytest.skip('the wall-clock cap cut in (machine overloaded): not a work-count result')
    assert alone[0].cost != alone[1].cost
    assert both.cost <= min(r.cost for r in alone)


@pytest.mark.parametrize('closed', [True, False])
def test_more_kicks_never_give_a_longer_tour(closed):
    d = _instance(250, 2)
    costs = [tsp.solve(d, closed, 'ils', time_budget_s=100.0, kicks=k, stall_kicks=10 ** 9).cost
             for k in (0, 50, 200, 600)]
    assert costs == sorted(costs, reverse=True) and costs[-1] < costs[0]


def test_a_larger_budget_never_gives_a_longer_tour():
    d = _instance(200, 3)
    runs = [tsp.solve(d, True, 'ils', time_budget_s=b) for b in (0.05, 0.1, 0.3)]
    if any(r.capped for r in runs):
        pytest.skip('the wall-clock cap cut in (machine overloaded): not a work-count result')
    costs = [r.cost for r in runs]
    assert costs == sorted(costs, reverse=True)


@pytest.mark.skipif(not (TSPLIB_DIR / 'pcb442.tsp').is_file(), reason='no shared TSPLIB set')
def test_smallest_shared_instance_is_near_its_proven_optimum():
    optimum = tsplib.read_optima(TSPLIB_DIR / 'optima.txt')['pcb442']
    d = tsplib.read(TSPLIB_DIR / 'pcb442.tsp').distances()
    result = tsp.solve(d, True, 'ils')
    assert optimum <= result.cost
    if not result.capped:
        assert result.cost <= 1.01 * optimum
