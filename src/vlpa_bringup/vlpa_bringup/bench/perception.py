"""`vlpa bench perception --data DIR [--cv K]`: a pointing backend on the benchmark tiles.

For each tile in DIR/images: buildings found, time per tile (median of --repeat runs), and the
KNN error of the found buildings against the tile's human waypoints (DIR/human/N.waypoints):
the papers' definition (nearest neighbour both ways, mean of each direction, average of the two
means) in the papers' projection, and the same in true metres (ENU at the tile centre). Recall
is the share of human waypoints with a found building within 30 m (true metres), precision the
share of found buildings within 30 m of a human waypoint, both pooled over the tiles. The
baseline, measured in the same run, is the paper's own Molmo-7B-O points
(DIR/vlm_points/molmo_raw_uav_vla.txt) scored the same way; the published UAV-VLA KNN figure is
printed beside it. Home is not part of either point set. Each backend gets the tile's ground
resolution from its geo-reference.

``--cv K`` (classical only) adds leave-tiles-out cross-validation: the tiles are cut into K
folds of consecutive tile numbers; for each fold the parameter set (of ``--candidates`` random
sets drawn from TUNED_RANGES, the same for every fold) with the lowest mean KNN on the other
K-1 folds is picked and scored on the held-out fold. Printed per fold and as
mean / median / worst tile, beside the in-sample figure (the set picked on all tiles, scored on
them) and Molmo's points on the same tiles.
"""
import argparse
import csv
from dataclasses import dataclass
import logging
import os
from pathlib import Path
import platform
import statistics
import time
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from vlpa_bridge.qgc_files import read_waypoints
from vlpa_bringup.evaluation.metrics import knn_error, papers_projection
from vlpa_perception.pointing import decode_image, make_backend
from vlpa_perception.pointing.classical import ClassicalBackend
from vlpa_perception.pointing.parsers import parse_molmo_points
from vlpa_planning.geo import GeoReference, LocalFrame

PAPER_UAV_VLA_KNN_MEAN_M = 34.22
MATCH_RADIUS_M = 30.0
# The tuning objective of a tile where nothing was found (KNN is undefined there): about the
# diagonal of a nano30 tile, worse than any answer with points.
EMPTY_TILE_KNN_M = 1000.0
# The ranges the random parameter sets of --cv are drawn from (uniformly).
TUNED_RANGES = {
    'bright_contrast': (25.0, 60.0), 'dark_contrast': (25.0, 70.0),
    'colour_contrast': (14.0, 35.0), 'min_fill': (0.35, 0.7), 'max_aspect': (3.0, 6.0),
    'min_vegetation_ring': (0.0, 0.3), 'min_building_m2': (30.0, 120.0),
    'max_building_m2': (3000.0, 8000.0), 'dark_max_texture': (6.0, 16.0),
    'dark_min_fill': (0.55, 0.85), 'large_min_m2': (200.0, 1500.0),
    'large_min_lightness': (160.0, 215.0), 'large_max_chroma': (8.0, 22.0),
    'large_max_texture': (3.0, 10.0), 'large_min_fill': (0.45, 0.8), 'smooth_m': (0.0, 1.5),
    'min_score': (0.0, 0.4),
}

Pixels = list[tuple[float, float]]


@dataclass(frozen=True)
class BenchTile:
    """A tile with what scoring needs: its pixels, geo-reference and human waypoints."""

    index: int
    image: np.ndarray
    georef: GeoReference
    human_latlon: np.ndarray

    @property
    def metres_per_px(self) -> float:
        east, north = self.georef.metres_per_pixel()
        return float(np.sqrt(east * north))


@dataclass(frozen=True)
class TileScore:
    tile: int
    found: int
    knn_papers: float
    knn_true: float
    matched_humans: int
    humans: int
    matched_found: int

    @property
    def objective(self) -> float:
        return self.knn_papers if np.isfinite(self.knn_papers) else EMPTY_TILE_KNN_M


@dataclass(frozen=True)
class Fold:
    test_tiles: tuple[int, ...]
    chosen: str
    scores: list[TileScore]


# A learner fits on training tiles and returns (a description, a detector: tile -> pixels).
Learner = Callable[[list[BenchTile]], tuple[str, Callable[[BenchTile], Pixels]]]


def score(pixels: Pixels, tile: BenchTile) -> TileScore:
    """KNN (papers' projection and true metres), and matches within MATCH_RADIUS_M, of pixels."""
    human = tile.human_latlon
    if not pixels:
        return TileScore(tile.index, 0, float('nan'), float('nan'), 0, len(human), 0)
    latlon = np.array([tile.georef.pixel_to_latlon(x, y) for x, y in pixels])
    papers = knn_error(papers_projection(latlon), papers_projection(human))
    frame = LocalFrame(*tile.georef.pixel_to_latlon(tile.georef.width_px / 2,
                                                    tile.georef.height_px / 2))
    ours = np.array([frame.to_enu(*p) for p in latlon])
    theirs = np.array([frame.to_enu(*p) for p in human])
    to_human, _ = cKDTree(theirs).query(ours)
    to_ours, _ = cKDTree(ours).query(theirs)
    return TileScore(tile.index, len(pixels), papers, knn_error(ours, theirs),
                     int((to_ours <= MATCH_RADIUS_M).sum()), len(human),
                     int((to_human <= MATCH_RADIUS_M).sum()))


def folds_of(indices: list[int], count: int) -> list[tuple[int, ...]]:
    """`count` folds of consecutive tile numbers, sizes differing by at most one."""
    ordered = sorted(indices)
    if not 2 <= count <= len(ordered):
        raise ValueError(f'--cv needs 2..{len(ordered)} folds, got {count}')
    return [tuple(int(i) for i in part) for part in np.array_split(ordered, count)]


def cross_validate(tiles: list[BenchTile], learner: Learner, count: int) -> list[Fold]:
    """Fit on all folds but one, score the held-out one, for every fold."""
    result = []
    for test in folds_of([t.index for t in tiles], count):
        chosen, detect = learner([t for t in tiles if t.index not in test])
        result.append(Fold(test, chosen, [score(detect(t), t) for t in tiles
                                          if t.index in test]))
    return result


class ClassicalTuner:
    """A learner picking, among parameter sets of the classical backend, the one with the lowest
    mean KNN on its training tiles. Detections are cached per (set, tile): every fold reuses
    them, and only the choice depends on the fold."""

    def __init__(self, candidates: list[dict]):
        self.candidates = candidates
        self._found: dict[tuple[int, int], Pixels] = {}
        self._backends = []
        for params in candidates:
            backend = ClassicalBackend(**params)
            backend.load()
            self._backends.append(backend)

    def detect(self, candidate: int, tile: BenchTile) -> Pixels:
        key = (candidate, tile.index)
        if key not in self._found:
            found = self._backends[candidate].point(tile.image, ['building'],
                                                    metres_per_px=tile.metres_per_px)
            self._found[key] = [(o.x, o.y) for o in found]
        return self._found[key]

    def best(self, tiles: list[BenchTile]) -> tuple[int, float]:
        """The set with the lowest mean KNN on `tiles`, and that mean."""
        means = [statistics.fmean(score(self.detect(c, t), t).objective for t in tiles)
                 for c in range(len(self.candidates))]
        best = int(np.argmin(means))
        return best, means[best]

    def __call__(self, tiles: list[BenchTile]):
        best, mean = self.best(tiles)
        return f'set {best} (train KNN {mean:.1f} m)', lambda tile: self.detect(best, tile)


def classical_candidates(count: int, seed: int = 0) -> list[dict]:
    """`count` parameter sets drawn uniformly from TUNED_RANGES (they do not depend on any
    tile, so no held-out tile has a say in which sets a fold chooses from)."""
    rng = np.random.default_rng(seed)
    return [{name: float(rng.uniform(lo, hi)) for name, (lo, hi) in TUNED_RANGES.items()}
            for _ in range(count)]


def _georefs(data: Path) -> dict[int, GeoReference]:
    with open(data / 'georef.csv', newline='') as handle:
        return {int(row['image']): GeoReference(
            float(row['nw_lat']), float(row['nw_lon']), float(row['se_lat']),
            float(row['se_lon']), int(row['width_px']), int(row['height_px']))
            for row in csv.DictReader(handle)}


def _molmo_points(data: Path) -> dict[int, Pixels]:
    path = data / 'vlm_points' / 'molmo_raw_uav_vla.txt'
    if not path.exists():
        return {}
    replies = {}
    for line in path.read_text().splitlines():
        if line.strip():
            tile, text = line.split(',', 1)
            replies[int(tile)] = text
    return {tile: [(p.x, p.y) for p in parse_molmo_points(text, 512, 512).points]
            for tile, text in replies.items()}


def load_bench_tiles(data: Path) -> list[BenchTile]:
    """The tiles of DIR/images with their georef.csv rows and human waypoints."""
    georefs = _georefs(data) if (data / 'georef.csv').exists() else {}
    tiles = []
    for path in sorted((data / 'images').glob('*.jpg'), key=lambda p: int(p.stem)):
        index = int(path.stem)
        human = read_waypoints(data / 'human' / f'{index}.waypoints')
        tiles.append(BenchTile(index, decode_image(path), georefs[index],
                               np.array([(item.lat, item.lon) for item in human.items])))
    return tiles


def _summary(values) -> str:
    finite = [v for v in values if np.isfinite(v)]
    if not finite:
        return 'n/a'
    missing = len(values) - len(finite)
    return (f'mean {statistics.fmean(finite):7.2f}  median {statistics.median(finite):7.2f}  '
            f'worst {max(finite):7.2f}  ({len(finite)} tiles'
            + (f', {missing} with nothing found)' if missing else ')'))


def _matches(scores: list[TileScore]) -> str:
    humans = sum(s.humans for s in scores)
    found = sum(s.found for s in scores)
    recall = sum(s.matched_humans for s in scores) / humans if humans else float('nan')
    precision = sum(s.matched_found for s in scores) / found if found else float('nan')
    return (f'recall {recall:.2f} ({humans} waypoints), precision {precision:.2f} '
            f'({found} found) within {MATCH_RADIUS_M:.0f} m')


def _report(what: str, scores: list[TileScore]) -> None:
    print(f'{what} KNN papers (m): {_summary([s.knn_papers for s in scores])}')
    print(f'{" " * len(what)} KNN true (m):   {_summary([s.knn_true for s in scores])}; '
          f'{_matches(scores)}')


def _run_cv(tiles: list[BenchTile], molmo: dict[int, Pixels], defaults: list[TileScore],
            args) -> None:
    logging.getLogger('vlpa_perception.loading').setLevel(logging.WARNING)
    tuner = ClassicalTuner(classical_candidates(args.candidates))
    started = time.perf_counter()
    folds = cross_validate(tiles, tuner, args.cv)
    print(f'\ncross-validation: {args.cv} folds, {len(tuner.candidates)} classical parameter '
          f'sets, {time.perf_counter() - started:.0f} s')
    held_out = []
    for number, fold in enumerate(folds, 1):
        held_out += fold.scores
        tiles_text = ','.join(str(i) for i in fold.test_tiles)
        print(f'fold {number} (tiles {tiles_text}): {fold.chosen}; held-out KNN papers '
              f'{_summary([s.knn_papers for s in fold.scores])}')
    best, _ = tuner.best(tiles)
    _report('held out, all folds:', held_out)
    _report(f'in-sample (set {best}, picked on all tiles):',
            [score(tuner.detect(best, t), t) for t in tiles])
    print('  its parameters: ' + ', '.join(f'{k}={v:.3g}'
                                           for k, v in tuner.candidates[best].items()))
    _report('defaults, in-sample:', defaults)
    if molmo:
        _report('Molmo-7B-O points, same tiles:',
                [score(molmo.get(t.index, []), t) for t in tiles])


def main(argv=None) -> int:
    """Run the benchmark; prints a table; returns a process exit code."""
    parser = argparse.ArgumentParser(prog='vlpa bench perception',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--data', type=Path, required=True, help='the nano30 benchmark folder')
    parser.add_argument('--backend', default='classical')
    parser.add_argument('--repeat', type=int, default=3, help='timing runs per tile (median)')
    parser.add_argument('--cv', type=int, default=0,
                        help='leave-tiles-out cross-validation folds (classical only; 0: none)')
    parser.add_argument('--candidates', type=int, default=100,
                        help='random parameter sets --cv chooses from')
    args = parser.parse_args(argv)
    if not list((args.data / 'images').glob('*.jpg')):
        print(f'no tiles in {args.data / "images"}')
        return 2
    if args.cv and args.backend != 'classical':
        print('--cv tunes the classical backend only')
        return 2
    tiles = load_bench_tiles(args.data)
    molmo = _molmo_points(args.data)
    backend = make_backend(args.backend)
    started = time.perf_counter()
    backend.load()
    load_s = time.perf_counter() - started
    print(f'machine: {platform.machine()} {platform.processor() or ""} {os.cpu_count()} CPUs, '
          f'Python {platform.python_version()}; backend {args.backend} loaded in {load_s:.2f} s')
    print('KNN error in metres vs human waypoints; "papers" = lon*111320*cos(lat) projection, '
          '"true" = ENU metres')
    print(f'{"tile":>4} {"human":>5} {"found":>5} {"ms":>7} {"KNN papers":>10} '
          f'{"KNN true":>9} | {"molmo":>5} {"KNN papers":>10} {"KNN true":>9}')
    ours, theirs, times = [], [], []
    for tile in tiles:
        runs, found = [], []
        for _ in range(max(args.repeat, 1)):
            started = time.perf_counter()
            found = backend.point(tile.image, ['building'], metres_per_px=tile.metres_per_px)
            runs.append((time.perf_counter() - started) * 1000.0)
        ours.append(score([(o.x, o.y) for o in found], tile))
        theirs.append(score(molmo.get(tile.index, []), tile))
        times.append(statistics.median(runs))
        print(f'{tile.index:>4} {ours[-1].humans:>5} {ours[-1].found:>5} {times[-1]:>7.1f} '
              f'{ours[-1].knn_papers:>10.2f} {ours[-1].knn_true:>9.2f} | '
              f'{theirs[-1].found:>5} {theirs[-1].knn_papers:>10.2f} '
              f'{theirs[-1].knn_true:>9.2f}')
    print(f'\n{args.backend} buildings per tile: {_summary([s.found for s in ours])}')
    print(f'{args.backend} time per tile (ms): {_summary(times)}')
    _report(args.backend, ours)
    _report('Molmo-7B-O points (paper run, same tiles, same scoring)', theirs)
    print(f'published UAV-VLA KNN mean (30 tiles, its planned path vs human): '
          f'{PAPER_UAV_VLA_KNN_MEAN_M:.2f} m')
    if args.backend == 'classical':
        print('note: the classical defaults are the parameter set --cv 5 picks on all of '
              'tiles 1-20: these are in-sample figures' +
              ('' if args.cv else ' (--cv gives held-out ones)'))
    if args.cv:
        _run_cv(tiles, molmo, ours, args)
    return 0
