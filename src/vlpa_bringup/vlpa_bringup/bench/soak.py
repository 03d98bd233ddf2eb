"""`vlpa bench soak`: memory of the tsp and astar nodes over many sequential missions.

Starts the two planning nodes as the graph does (own processes, a private namespace), then
publishes one Scene at a time and waits for its route/refined before the next. The scenes are
the ground truth of synthetic tiles (`make_tile(seed)`, the bundled example's kind: buildings
as targets, lake outlines as obstacle regions), cycling over `--tiles` seeds, each mission with
its own id. Prints each node's RSS (VmRSS) every `--every` missions and its growth per 100
missions: the least-squares slope over the samples after the first interval (the first
missions also fill the allocator and the DDS history, which is bounded).
"""

import argparse
import os
import platform
import threading
import time
import uuid

import numpy as np
from sensor_msgs.msg import NavSatFix
from vlpa_interfaces.msg import ErrorCode, MissionOptions, Route, Scene
from vlpa_perception.synthetic import make_tile
from vlpa_planning.conversions import default_home_pixel, georef_to_msg, pointed_object
from vlpa_planning.geo import GeoReference
from vlpa_planning.ros_common import LATCHED

from vlpa_bringup.graph import NODES, Supervisor
from vlpa_bringup.ros_session import RosSession

PLANNING_NODES = tuple(spec for spec in NODES if spec.name in ('tsp', 'astar'))
GEOREF = GeoReference(42.8845, -85.4235, 42.877582, -85.414087, 512, 512)  # the example's


def tile_scene(seed: int) -> Scene:
    """The Scene of synthetic tile `seed` (512 px, the example's bounds), mission id unset."""
    _, truth = make_tile(seed=seed, size=GEOREF.width_px)
    home = default_home_pixel(GEOREF)
    lat, lon = GEOREF.pixel_to_latlon(*home)
    scene = Scene(
        georef=georef_to_msg(GEOREF), home=NavSatFix(latitude=lat, longitude=lon),
        targets=[pointed_object('building', *b.centre, GEOREF) for b in truth.buildings],
        obstacles=[pointed_object('lake', *np.mean(lake, axis=0), GEOREF, region=lake)
                   for lake in truth.lakes],
        options=MissionOptions(altitude_m=100.0, return_home=True, fly_around=True,
                               orbit_radius_m=30.0))
    scene.header.frame_id = 'map'
    scene.error = ErrorCode(code=ErrorCode.SUCCESS, name='SUCCESS')
    return scene


def rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    raise RuntimeError(f'no VmRSS for pid {pid}')


def growth_per_100(missions: list[int], rss: list[float]) -> float:
    """Least-squares slope of RSS (MB) against missions, times 100."""
    return float(np.polyfit(missions, rss, 1)[0] * 100) if len(missions) > 1 else float('nan')


def soak(missions: int, every: int, tiles: int, timeout_s: float, startup_s: float) -> dict:
    """Run the soak; returns {'missions': [...], 'rss': {node: [...]}, 'failed': n,
    'latency_s': [...]} (RSS sampled at mission 0, every, 2 * every, ...)."""
    scenes = [tile_scene(30 + k) for k in range(tiles)]
    namespace = f'/soak_{uuid.uuid4().hex[:8]}'
    supervisor = Supervisor(namespace=namespace, nodes=PLANNING_NODES, max_restarts=0,
                            extra_args=('--log-level', 'warn'))  # no line per mission
    samples = {'missions': [], 'rss': {spec.name: [] for spec in PLANNING_NODES}, 'failed': 0,
               'latency_s': []}
    supervisor.start()
    try:
        with RosSession(namespace) as session:
            session.wait_for_nodes(supervisor, threading.Event(), startup_s)
            done = {}
            session.node.create_subscription(
                Route, 'route/refined', lambda r: done.setdefault(r.mission_id, r.error.code),
                LATCHED)
            pub = session.node.create_publisher(Scene, 'scene', LATCHED)
            for i in range(missions + 1):
                if i % every == 0:
                    samples['missions'].append(i)
                    for name, pid in supervisor.pids.items():
                        samples['rss'][name].append(rss_mb(pid))
                    print(f'{i:>6} ' + ' '.join(f'{samples["rss"][n][-1]:>9.1f}'
                                                for n in supervisor.pids), flush=True)
                if i == missions:
                    break
                scene = scenes[i % tiles]
                scene.mission_id = f'soak-{i}'
                started = time.monotonic()
                pub.publish(scene)
                while scene.mission_id not in done:
                    supervisor.poll()
                    if time.monotonic() - started > timeout_s:
                        raise RuntimeError(f'no route/refined for {scene.mission_id} within '
                                           f'{timeout_s} s')
                    session.executor.spin_once(timeout_sec=0.05)
                samples['latency_s'].append(time.monotonic() - started)
                samples['failed'] += done.pop(scene.mission_id) != ErrorCode.SUCCESS
    finally:
        supervisor.stop()
    return samples


def main(argv=None):
    parser = argparse.ArgumentParser(prog='vlpa bench soak', description=__doc__.split('\n')[0])
    parser.add_argument('--missions', type=int, default=500, help='missions to run')
    parser.add_argument('--every', type=int, default=50, help='sample RSS every N missions')
    parser.add_argument('--tiles', type=int, default=10,
                        help='synthetic tiles (seeds 30, 31, ...) the missions cycle over')
    parser.add_argument('--timeout-s', type=float, default=30.0,
                        help='longest wait for one mission')
    parser.add_argument('--startup-s', type=float, default=180.0,
                        help='longest wait for the nodes to be ready')
    args = parser.parse_args(argv)
    if args.missions < 2 * args.every:
        parser.error('--missions must be at least twice --every (a slope needs two samples '
                     'after the first interval)')
    print(f'machine: {platform.platform()}, {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cpus, python {platform.python_version()}, '
          f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}')
    print('RSS (MB) by missions done')
    print(f'{"mission":>6} ' + ' '.join(f'{spec.name:>9}' for spec in PLANNING_NODES))
    result = soak(args.missions, args.every, args.tiles, args.timeout_s, args.startup_s)
    steady = result['missions'][1:]
    p50, p99 = np.percentile(result['latency_s'], [50, 99]) * 1e3
    print(f'{args.missions} missions, {result["failed"]} failed routes, scene -> '
          f'route/refined p50 {p50:.0f} ms, p99 {p99:.0f} ms')
    for name, rss in result['rss'].items():
        print(f'{name}: {rss[0]:.1f} -> {rss[-1]:.1f} MB, growth '
              f'{growth_per_100(steady, rss[1:]):+.2f} MB per 100 missions '
              f'(slope over missions {steady[0]}-{steady[-1]})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
