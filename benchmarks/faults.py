"""Benchmark, not a test: a `vlpa up` graph on loopback driven through bad input, crashes, load
and a lossy vehicle link, printed as tables.

    vlpa bench faults [--quick] [--seeds N] [--only bad crash load link] [--soak MISSIONS]

1. Bad input: each goal -> the code it is answered with, seconds to the answer, node restarts;
   then a good mission, which must succeed.
2. A stage killed (kill -9) mid-mission: the stage is stopped (SIGSTOP) before the goal, so the
   mission waits in it, and killed once the graph's log shows the stage before it is done.
   Outcome, code, time, restarts, whether the mission's files exist (data lost: no files for
   a SUCCESS).
3. Load: 8 `vlpa plan` processes at once (separate clients, separate folders), beyond the
   mission node's max_missions: exit codes, times, whether each folder holds its own mission.
4. The link-loss matrix (benchmarks/link_faults.py's uploads through the lossy UDP proxy to the
   MAVSDK vehicle): success rate, false successes (must be 0), times.
5. With --soak N: `vlpa bench soak` over N missions (RSS growth of the tsp and astar nodes).

--quick (about 2-3 minutes on 2 cores): 3 seeds at 0 and 20 % loss, no soak. The graph, the
vehicle and the proxy are the test suite's helpers (tests/graph, tests/bridge).
"""

import argparse
import json
import math
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / 'tests' / 'graph'), str(REPO / 'tests' / 'bridge'),
                str(REPO / 'benchmarks')]

from graph_helpers import (BOUNDS, PAPER_INSTRUCTION, children, goal_for,  # noqa: E402
                           plan, running_graph)
from vlpa_bringup.graph import GraphError  # noqa: E402
from vlpa_interfaces.msg import ErrorCode  # noqa: E402

# each stage, and what the graph logs once a mission has reached it (the stage before is done)
STAGES = (('pointing', ': planning "'), ('tsp', ' obstacles'), ('astar', ': ordered '),
          ('bridge', ': refined '))
CONCURRENT = 8


def restarts(log: Path) -> int:
    return log.read_text().count('; restarting (')


def _write(folder: Path, name: str, data: bytes) -> str:
    path = folder / name
    path.write_bytes(data)
    return str(path)


def _jpeg_claiming(width: int, height: int) -> bytes:
    """A small real JPEG whose frame header claims width x height (a decompression bomb)."""
    _, jpeg = cv2.imencode('.jpg', np.zeros((16, 16, 3), np.uint8))
    data = bytearray(jpeg.tobytes())
    sof = data.index(b'\xff\xc0')
    data[sof + 5:sof + 9] = height.to_bytes(2, 'big') + width.to_bytes(2, 'big')
    return bytes(data)


def bad_goals(folder: Path):
    """(what, goal) for each bad input."""
    def goal(**change):
        g = goal_for(folder, out='bad')
        for name, value in change.items():
            if name.startswith('georef_'):
                setattr(g.georef, name[len('georef_'):], value)
            else:
                setattr(g, name, value)
        return g
    rng = np.random.default_rng(0)
    nw_lat, _, se_lat, _ = BOUNDS
    return [
        ('image missing', goal(image_path=str(folder / 'absent.png'))),
        ('image empty', goal(image_path=_write(folder, 'empty.png', b''))),
        ('image random bytes', goal(image_path=_write(
            folder, 'noise.png', rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()))),
        ('image is text', goal(image_path=_write(folder, 'text.jpg', b'not an image\n' * 50))),
        ('JPEG claiming 65000x65000 px', goal(image_path=_write(
            folder, 'bomb.jpg', _jpeg_claiming(65000, 65000)))),
        ('bounds NaN', goal(georef_nw_lat=math.nan)),
        ('bounds inverted', goal(georef_nw_lat=se_lat, georef_se_lat=nw_lat)),
        ('bounds zero area', goal(georef_se_lat=nw_lat)),
        ('instruction empty', goal(instruction='')),
        ('instruction 20,000 characters', goal(instruction='fly ' * 5000)),
        ('instruction all Cyrillic', goal(instruction='облететь каждое здание на высоте')),
        ('altitude -50 m', goal(instruction='Fly over each building at -50 m and return home.')),
        ('altitude 5000 m', goal(instruction='Fly over each building at 5000 m and return.')),
        ('output_dir outside the roots', goal(output_dir='/etc/vlpa_bench')),
    ]


def section_bad_input(folder: Path, node, log: Path) -> bool:
    print('\n## 1. Bad input (answer, seconds, node restarts)\n')
    print(f'| {"input":<32} | {"answer":<26} | {"s":>5} | restarts |')
    print(f'| {"-" * 32} | {"-" * 26} | {"-" * 5} | -------- |')
    ok = True
    for what, goal in bad_goals(folder):
        before = restarts(log)
        started = time.monotonic()
        result, _ = plan(node, goal, timeout=60.0)
        elapsed = time.monotonic() - started
        code = result.error.name
        ok &= result.error.code not in (ErrorCode.SUCCESS, ErrorCode.UNKNOWN)
        print(f'| {what:<32} | {code:<26} | {elapsed:5.2f} | {restarts(log) - before:>8} |')
    good, _ = plan(node, goal_for(folder, out='after_bad'))
    print(f'\nthe next good mission: {good.error.name}')
    return ok and good.error.code == ErrorCode.SUCCESS


def stage_pids(up) -> dict[str, int]:
    return {name: pid for pid, cmd in children(up.pid).items() for name, _ in STAGES
            if f'.{name}_node' in cmd}


def section_crash(folder: Path, node, up, log: Path) -> bool:
    print('\n## 2. A stage killed (kill -9) while the mission is in it\n')
    print('| stage killed | outcome | s | restarts | files | data lost |')
    print('| --- | --- | --- | --- | --- | --- |')
    ok = True
    for name, reached in STAGES:
        pid = stage_pids(up)[name]
        os.kill(pid, signal.SIGSTOP)
        killed = threading.Event()
        seen = log.read_text().count(reached)

        def kill_when_reached(pid=pid, reached=reached, seen=seen, killed=killed):
            deadline = time.monotonic() + 60.0
            while log.read_text().count(reached) <= seen and time.monotonic() < deadline:
                time.sleep(0.05)
            killed.set()
            os.kill(pid, signal.SIGKILL)
        killer = threading.Thread(target=kill_when_reached)
        before = restarts(log)
        started = time.monotonic()
        killer.start()
        try:
            result, _ = plan(node, goal_for(folder, out=f'crash_{name}'), timeout=120.0)
            outcome = result.error.name + \
                (f' ({result.failed_stage})' if result.failed_stage else '')
            succeeded = result.error.code == ErrorCode.SUCCESS
        except GraphError as exc:
            outcome, succeeded = f'no result: {exc}', False
            print(f'    graph log:\n{log.read_text()[-3000:]}')
        finally:
            killer.join()
        elapsed = time.monotonic() - started
        files = (folder / f'crash_{name}' / 'mission.plan').is_file()
        lost = succeeded and not files
        ok &= succeeded and not lost
        print(f'| {name} | {outcome} | {elapsed:.2f} | {restarts(log) - before} | '
              f'{"yes" if files else "no"} | {"YES" if lost else "no"} |')
    return ok


def section_load(folder: Path, namespace: str) -> bool:
    print(f'\n## 3. {CONCURRENT} `vlpa plan` processes at once\n')
    goal = goal_for(folder, out='unused')
    runs = []
    started = time.monotonic()
    for k in range(CONCURRENT):
        out = folder / f'load_{k}'
        runs.append((out, subprocess.Popen(
            [sys.executable, '-m', 'vlpa_bringup.cli', 'plan', '--namespace', namespace,
             '--image', goal.image_path, '--bounds', ','.join(map(str, BOUNDS)),
             '--instruction', PAPER_INSTRUCTION, '--out', str(out), '--timeout', '300'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)))
    times, codes, missions, queued = [], [], set(), 0
    for out, process in runs:
        output, _ = process.communicate(timeout=360)
        times.append(time.monotonic() - started)
        codes.append(process.returncode)
        queued += 'queued' in output
        summary = out / 'summary.json'
        if summary.is_file():
            written = json.loads(summary.read_text())
            if Path(written['files']['plan']).parent == out:
                missions.add(written['mission_id'])
        if process.returncode:
            print(f'    a client failed:\n{output[-800:]}')
    print(f'succeeded {codes.count(0)}/{CONCURRENT} ({queued} waited in the queue); folders '
          f'holding their own, distinct mission {len(missions)}/{CONCURRENT}; done after median '
          f'{statistics.median(times):.1f} s, the last {max(times):.1f} s')
    return codes.count(0) == len(missions) == CONCURRENT


def section_link(seeds: int, losses) -> bool:
    import link_faults
    print(f'\n## 4. Link loss: uploads through the lossy proxy to the MAVSDK vehicle, {seeds} '
          'seeds each\n')
    args = argparse.Namespace(mode='upload', duplicate=0.0, reorder=0.0, item_timeout=0.25,
                              retries=5)
    mission = link_faults.lawnmower_mission(2, 5)
    print('| loss | success | false successes | median s | max s |')
    print('| --- | --- | --- | --- | --- |')
    false_total = 0
    for loss in losses:
        outcomes = [link_faults.run_once(args, loss, mission, seed) for seed in range(seeds)]
        succeeded = sum(result.ok for result, _, _ in outcomes)
        false = sum(false_ok for _, false_ok, _ in outcomes)
        false_total += false
        times = [elapsed for _, _, elapsed in outcomes]
        print(f'| {loss:.0%} | {succeeded}/{seeds} | {false} | {statistics.median(times):.1f} | '
              f'{max(times):.1f} |')
    return false_total == 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='3 seeds at 0 and 20 %% loss')
    parser.add_argument('--seeds', type=int, default=10, help='link-loss seeds per level')
    parser.add_argument('--only', nargs='+', choices=('bad', 'crash', 'load', 'link'),
                        default=('bad', 'crash', 'load', 'link'), help='these sections only')
    parser.add_argument('--soak', type=int, default=0, metavar='MISSIONS',
                        help='also run `vlpa bench soak` over this many missions')
    args = parser.parse_args()
    seeds, losses = (3, (0.0, 0.2)) if args.quick else (args.seeds, (0.0, 0.2, 0.5))
    print(f'# vlpa faults bench: {platform.node()}, {os.cpu_count()} cores, '
          f'load {os.getloadavg()[0]:.1f}')
    verdicts = {}
    with tempfile.TemporaryDirectory(prefix='vlpa_faults_') as tmp:
        folder = Path(tmp)
        if {'bad', 'crash', 'load'} & set(args.only):
            with running_graph(folder, '--output-root', str(folder)) as (namespace, node, up,
                                                                         log):
                if 'bad' in args.only:
                    verdicts['bad input'] = section_bad_input(folder, node, log)
                if 'crash' in args.only:
                    verdicts['crash'] = section_crash(folder, node, up, log)
                if 'load' in args.only:
                    verdicts['load'] = section_load(folder, namespace)
        if 'link' in args.only:
            verdicts['link'] = section_link(seeds, losses)
    if args.soak:
        from vlpa_bringup.bench import soak
        print(f'\n## 5. Soak: {args.soak} missions\n')
        soak.main(['--missions', str(args.soak)])
    print('\n' + ', '.join(f'{name}: {"held" if held else "BROKEN"}'
                           for name, held in verdicts.items()))
    return 0 if all(verdicts.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
