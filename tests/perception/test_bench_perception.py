"""`vlpa bench perception` on a small benchmark-shaped folder made here from synthetic tiles."""
import cv2
import numpy as np
import pytest

from vlpa_bridge.mission import Mission, MissionItem
from vlpa_bridge.qgc_files import write_waypoints
from vlpa_bringup.bench.perception import (BenchTile, cross_validate, folds_of,
                                           load_bench_tiles, main, score)
from vlpa_perception.synthetic import make_tile
from vlpa_planning.geo import GeoReference


def _bench_folder(path, tiles):
    """A nano30-shaped folder: synthetic tiles, their true roofs as the human waypoints."""
    (path / 'images').mkdir()
    (path / 'human').mkdir()
    rows = ['image,nw_lat,nw_lon,se_lat,se_lon,width_px,height_px']
    for tile in tiles:
        image, truth = make_tile(seed=tile)
        cv2.imwrite(str(path / 'images' / f'{tile}.jpg'),
                    cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        georef = GeoReference(42.88, -85.41, 42.873, -85.40, 512, 512)
        rows.append(f'{tile},42.88,-85.41,42.873,-85.40,512,512')
        items = tuple(MissionItem(16, 3, *georef.pixel_to_latlon(*b.centre), 100.0)
                      for b in truth.buildings)
        write_waypoints(path / 'human' / f'{tile}.waypoints',
                        Mission(42.879, -85.409, 250.0, items))
    (path / 'georef.csv').write_text('\n'.join(rows) + '\n')
    return path


def test_bench_runs_on_synthetic_tiles(tmp_path, capsys):
    _bench_folder(tmp_path, (1, 2))
    assert main(['--data', str(tmp_path), '--repeat', '1']) == 0
    out = capsys.readouterr().out
    table = [line.split() for line in out.splitlines() if line[:4].strip() in ('1', '2')]
    assert len(table) == 2
    # Against ground-truth "human" waypoints (random points would score ~150 m on this tile;
    # measured 47.5 m with two false roofs on tile 1, 4.1 m on tile 2).
    assert all(float(row[4]) < 60.0 for row in table), out
    assert sum(float(row[4]) for row in table) / 2 < 30.0, out
    assert '34.22' in out and 'Molmo-7B-O points' in out


def test_bench_without_tiles_fails_cleanly(tmp_path, capsys):
    assert main(['--data', str(tmp_path)]) == 2
    assert 'no tiles' in capsys.readouterr().out


@pytest.fixture(scope='module')
def six_tiles(tmp_path_factory):
    return load_bench_tiles(_bench_folder(tmp_path_factory.mktemp('bench'), range(1, 7)))


def _memoriser(seen: list):
    """A learner that remembers the training tiles' answers and knows nothing else: on a tile
    it was not trained on it answers with the points of the first tile it was."""
    def fit(tiles):
        seen.append({t.index for t in tiles})
        memory = {t.index: [t.georef.latlon_to_pixel(*p) for p in t.human_latlon]
                  for t in tiles}
        first = memory[min(memory)]
        return 'memory', lambda tile: memory.get(tile.index, first)
    return fit


def test_folds_are_consecutive_disjoint_and_cover_every_tile():
    folds = folds_of(list(range(1, 21)), 5)
    assert folds == [(1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16),
                     (17, 18, 19, 20)]
    assert [len(f) for f in folds_of(list(range(1, 8)), 3)] == [3, 2, 2]
    with pytest.raises(ValueError):
        folds_of([1, 2], 3)


def test_a_memorising_detector_scores_badly_on_held_out_folds(six_tiles):
    seen = []
    folds = cross_validate(six_tiles, _memoriser(seen), 3)
    assert [f.test_tiles for f in folds] == [(1, 2), (3, 4), (5, 6)]
    for fold, trained in zip(folds, seen):
        assert trained.isdisjoint(fold.test_tiles) and len(trained) == 4
    _, detect = _memoriser([])(six_tiles)
    in_sample = [score(detect(t), t) for t in six_tiles]
    held_out = [s for f in folds for s in f.scores]
    assert [s.tile for s in held_out] == list(range(1, 7))
    assert max(s.knn_papers for s in in_sample) < 1.0
    assert all(s.matched_humans == s.humans == s.found for s in in_sample)
    # Another tile's roofs: about as far off as random points (~150 m on these tiles).
    assert np.mean([s.knn_papers for s in held_out]) > 60.0
    assert sum(s.matched_humans for s in held_out) < 0.3 * sum(s.humans for s in held_out)


def test_score_counts_matches_within_30_m(six_tiles):
    tile = six_tiles[0]
    tile = BenchTile(tile.index, tile.image, tile.georef, tile.human_latlon[:1])
    x, y = tile.georef.latlon_to_pixel(*tile.human_latlon[0])
    # 10 px is ~16 m at this tile's ~1.56 m/px, 40 px ~62 m.
    result = score([(x + 10, y), (x + 40, y)], tile)
    assert (result.found, result.matched_found, result.matched_humans, result.humans) == \
        (2, 1, 1, 1)
    assert result.knn_true == pytest.approx(((16 + 62) / 2 + 16) / 2, abs=2.0)
    empty = score([], tile)
    assert np.isnan(empty.knn_papers) and empty.objective == 1000.0


def test_cv_on_the_bench_prints_every_fold_and_the_summaries(tmp_path, capsys):
    _bench_folder(tmp_path, range(1, 5))
    assert main(['--data', str(tmp_path), '--repeat', '1', '--cv', '2',
                 '--candidates', '1']) == 0
    out = capsys.readouterr().out
    assert 'fold 1 (tiles 1,2): set ' in out and 'fold 2 (tiles 3,4): set ' in out
    for what in ('held out, all folds:', 'in-sample (set', 'defaults, in-sample:'):
        line = next(line for line in out.splitlines() if line.startswith(what))
        assert 'mean' in line and 'median' in line and 'worst' in line, line
    assert 'recall' in out and 'precision' in out
    assert main(['--data', str(tmp_path), '--cv', '2', '--backend', 'molmo']) == 2
