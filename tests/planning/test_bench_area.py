"""`vlpa bench area` on a small scene: both kinds plan it, no segment touches a lake, the
sparse tour is as short as the dense one, and the main entry prints its table."""

import pytest

from vlpa_bringup.bench import area
from vlpa_planning import planner


def test_small_area_scene_sparse_and_dense(capsys, monkeypatch):
    planner.warm_up()
    dense = area.run_once(1024, 120, 7, None, 0.3)
    sparse = area.run_once(1024, 120, 7, planner.NEIGHBOURS, 0.3)
    assert dense['blocked'] == sparse['blocked'] == 0
    assert 0.05 < sparse['lake_share'] < 0.2
    assert sparse['length'] == pytest.approx(dense['length'], rel=0.01)
    assert sparse['settled'] < dense['settled'] / 5
    monkeypatch.setattr(area, 'QUICK', ((1024, 80, True),))
    assert area.main(['--quick']) == 0
    out = capsys.readouterr().out
    assert ' dense ' in out and ' sparse ' in out and 'settled_M' in out


def test_small_area_as_sorties_against_the_reference():
    planner.warm_up()
    run = area.run_once(1024, 80, 7, planner.NEIGHBOURS, 0.3, reference_s=1.0)
    assert run['sorties'] >= 3          # the limit is a fifth of the tour
    assert run['over'] == 0 and run['blocked'] == 0
    assert run['reference'] > 0
    assert abs(run['length'] / run['reference'] - 1) < 0.1
