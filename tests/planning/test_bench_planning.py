"""`vlpa bench planning` on the nano30 tiles, with the paper's own targets and lakes: the
issue's length goals, no leg through a lake, no target missed, and a QGC mission per tile and
kind that reads back, RTL last only when closed (needs the ../shared data; skips without it)."""

from vlpa_bridge.mission import MAV_CMD_NAV_RETURN_TO_LAUNCH
from vlpa_bridge.qgc_files import read_waypoints
from vlpa_bringup.bench import planning as bench
from vlpa_planning import planner


def test_tile_benchmark_meets_the_length_goals_and_writes_missions(nano30_dir, tmp_path,
                                                                   capsys):
    planner.warm_up()
    total = bench.run_tiles(nano30_dir, tmp_path, time_budget_s=0.3, repeats=1)
    assert total['open'] <= 41_400 and total['closed'] <= 59_500
    assert total['coll'] == 0 and total['miss'] == 0
    # the paper-style baseline must stay a real comparison: it plans every tile too
    assert total['base'] > total['open'] and total['dropped'] == 0
    for tile in range(1, 31):
        opened = read_waypoints(tmp_path / f'{tile}.waypoints')
        closed = read_waypoints(tmp_path / f'{tile}_closed.waypoints')
        assert opened.items and opened.items[-1].command != MAV_CMD_NAV_RETURN_TO_LAUNCH
        assert closed.items[-1].command == MAV_CMD_NAV_RETURN_TO_LAUNCH
    out = capsys.readouterr().out
    assert 'SUM 30 tiles' in out and 'baseline/ours open only' in out
