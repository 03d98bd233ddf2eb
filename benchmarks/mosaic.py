"""Benchmark, not a test: a whole `vlpa plan` of an orthomosaic, windows against one whole image.

    vlpa bench mosaic [--columns 6 --rows 5] [--data DIR] [--max-flight-km KM] [--only MODE]

The mosaic is the nano30 tiles (../shared/benchmark/nano30/images, 1-20, then 1-10 again for
a 6 x 5 grid: 3072 x 2560 px, about 4.6 x 3.8 km) side by side in one GeoTIFF (UTM 16N,
1.5 m/px, tiled, deflate). Each mode starts its own `vlpa up` graph on loopback with the
classical backend and plans the paper's instruction over the mosaic:

- `windows`: the defaults (1024 px windows of the classical backend's grid, 192 px overlap);
- `whole`: today's single pass, `window_px` 8192 (the whole mosaic in one window).

Printed per mode: the whole goal's time (client side), each stage's time from summary.json,
targets, obstacles, flown length, the pointing node's peak RSS (VmHWM), and how long a small
tile (the bundled example) planned by a second `vlpa plan` while the mosaic is in perception
took (the fairness of the windows' turns). Goal (issue #12): the whole plan <= 60 s on 2 cores.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import rasterio
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / 'tests' / 'graph'), str(REPO / 'tests')]

from graph_helpers import PAPER_INSTRUCTION, children, plan, running_graph  # noqa: E402
from raster_helpers import UTM16N, geotiff_transform  # noqa: E402
from vlpa_bringup.graph import default_params_file  # noqa: E402
from vlpa_interfaces.action import PlanMission  # noqa: E402
from vlpa_interfaces.msg import ErrorCode  # noqa: E402

NANO30 = Path(os.environ.get('VLPA_NANO30_DIR', REPO.parent / 'shared' / 'benchmark' / 'nano30'))
EXAMPLE = REPO / 'src' / 'vlpa_bringup' / 'vlpa_bringup' / 'example'
MODES = (('windows', {}), ('whole', {'window_px': 8192}))


def write_mosaic(path: Path, data: Path, columns: int, rows: int) -> None:
    tiles = sorted((int(p.stem), p) for p in (data / 'images').glob('*.jpg'))
    if not tiles:
        raise SystemExit(f'no nano30 tiles under {data / "images"} (set --data)')
    side = 512
    with rasterio.open(path, 'w', driver='GTiff', width=columns * side, height=rows * side,
                       count=3, dtype='uint8', crs=UTM16N, tiled=True, compress='deflate',
                       transform=rasterio.Affine.from_gdal(*geotiff_transform(UTM16N))) as out:
        for k in range(columns * rows):
            bgr = cv2.resize(cv2.imread(str(tiles[k % len(tiles)][1])), (side, side))
            window = rasterio.windows.Window((k % columns) * side, (k // columns) * side,
                                             side, side)
            out.write(np.moveaxis(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), -1, 0), window=window)


def _peak_mb(up, name: str) -> float:
    for pid, line in children(up.pid).items():
        if f'vlpa_{name}.' in line or f'.{name}_node' in line:
            with open(f'/proc/{pid}/status') as status:
                peak = next(v for v in status if v.startswith('VmHWM'))
            return int(peak.split()[1]) / 1024.0
    return float('nan')


def _small_plan(namespace: str, folder: Path, small: dict) -> None:
    """Start the bundled tile's `vlpa plan`; a thread puts its end time and output in `small`
    (its time is its own, not the area's)."""
    example = json.loads((EXAMPLE / 'example.json').read_text())
    bounds = ','.join(map(str, example['bounds']))
    process = subprocess.Popen(
        [sys.executable, '-m', 'vlpa_bringup.cli', 'plan', '--namespace', namespace,
         '--image', str(EXAMPLE / 'tile.png'), '--bounds', bounds,
         '--instruction', PAPER_INSTRUCTION, '--out', str(folder / 'small'), '--timeout', '600'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def wait():
        output, _ = process.communicate(timeout=600)
        small.update(ended=time.monotonic(), output=output, ok=process.returncode == 0)
    small.update(started=time.monotonic(), thread=threading.Thread(target=wait, daemon=True))
    small['thread'].start()


def run_mode(folder: Path, mosaic: Path, name: str, overrides: dict,
             max_flight_m: float, routing_budget_s: float) -> dict:
    params = yaml.safe_load(open(default_params_file()))
    params['/**/pointing']['ros__parameters'].update(overrides)
    params['/**/tsp']['ros__parameters']['routing_budget_s'] = routing_budget_s
    params_file = folder / f'{name}.yaml'
    params_file.write_text(yaml.safe_dump(params))
    goal = PlanMission.Goal(instruction=PAPER_INSTRUCTION, image_path=str(mosaic),
                            output_dir=str(folder / name), max_flight_m=max_flight_m)
    small = {}

    def on_feedback(feedback):
        if feedback.stage == 'perception' and 'window' in feedback.message and not small:
            _small_plan(namespace, folder / name, small)

    with running_graph(folder, '--params', str(params_file), '--output-root',
                       str(folder)) as (namespace, node, up, _log):
        if name == 'whole':  # no window feedback: the small plan starts with the goal
            _small_plan(namespace, folder / name, small)
        started = time.monotonic()
        result, _feedback = plan(node, goal, timeout=900.0, also=on_feedback)
        total = time.monotonic() - started
        small['thread'].join(timeout=600)
        small_s = small['ended'] - small['started']
        peak = _peak_mb(up, 'perception')
    if result.error.code != ErrorCode.SUCCESS:
        print(f'{name}: {result.failed_stage}: {result.error.name}: {result.error.message}')
        return {}
    summary = json.loads((folder / name / 'summary.json').read_text())
    return {'total': total, 'stages': summary['stage_times_s'],
            'targets': summary['targets_found'], 'obstacles': summary['obstacles'],
            'km': summary['length_m'] / 1000.0, 'sorties': len(summary['sorties']),
            'peak': peak, 'small': small_s,
            'small_ok': small['ok'] or small['output'][-300:]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--columns', type=int, default=6)
    parser.add_argument('--rows', type=int, default=5)
    parser.add_argument('--data', type=Path, default=NANO30, help='the nano30 folder')
    parser.add_argument('--only', choices=[m for m, _ in MODES], help='one mode only')
    parser.add_argument('--max-flight-km', type=float, default=0.0,
                        help='split into sorties of at most this (large mosaics need it: '
                        'a flight holds at most the bridge\'s max_items)')
    parser.add_argument('--routing-budget-s', type=float, default=3.0,
                        help="the tsp node's routing_budget_s (0: sorties cut from one tour)")
    args = parser.parse_args()
    print(f'# vlpa mosaic bench: {platform.node()}, {os.cpu_count()} cores, '
          f'load {os.getloadavg()[0]:.1f}; {args.columns} x {args.rows} nano30 tiles, '
          f'{args.columns * 512} x {args.rows * 512} px, classical backend')
    rows = {}
    with tempfile.TemporaryDirectory(prefix='vlpa_mosaic_') as tmp:
        folder = Path(tmp)
        mosaic = folder / 'mosaic.tif'
        write_mosaic(mosaic, args.data, args.columns, args.rows)
        for name, overrides in MODES:
            if args.only in (None, name):
                rows[name] = run_mode(folder, mosaic, name, overrides,
                                      args.max_flight_km * 1000.0, args.routing_budget_s)
    stages = ('perception', 'ordering', 'refinement', 'mission')
    print('\n| mode | whole plan s | ' + ' | '.join(f'{s} s' for s in stages)
          + ' | targets | obstacles | km | sorties | pointing peak MB | small tile meanwhile s |')
    print('|' + ' --- |' * (len(stages) + 8))
    for name, row in rows.items():
        if not row:
            print(f'| {name} | failed |')
            continue
        print(f'| {name} | {row["total"]:.1f} | '
              + ' | '.join(f'{row["stages"].get(s, float("nan")):.1f}' for s in stages)
              + f' | {row["targets"]} | {row["obstacles"]} | {row["km"]:.2f} | {row["sorties"]} | '
              f'{row["peak"]:.0f} | {row["small"]:.1f}'
              + ('' if row['small_ok'] is True else f' (failed: {row["small_ok"]})') + ' |')
    return 0 if all(rows.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
