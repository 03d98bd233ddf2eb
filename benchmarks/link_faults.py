"""Benchmark, not a test: uploads or readbacks through the faulty UDP proxy to the MAVSDK
vehicle over many seeds, at each loss level, with the success rate, the false successes and
the times: the link-loss matrix.

    python benchmarks/link_faults.py [--loss 0 0.2 0.5] [--seeds 10] [--mode readback]
        [--duplicate 0.05 --reorder 0.05] [--rows 2 --per-row 5]
        [--item-timeout 0.25 --retries 5]

--mode upload: the whole upload (transfer and readback) over the faulty link; readback: the
mission is uploaded over a clean link, then only download() goes over the faulty one. A false
success is an answer SUCCESS for a mission the vehicle does not hold, or a readback that does
not equal it (it must be 0). Each seed gets a fresh vehicle. The vehicle and the proxy are the
test suite's (tests/bridge: vehicle_sim.py, udp_proxy.py).
"""

import argparse
import collections
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests' / 'bridge'))

from bridge_helpers import HOME, Vehicle, free_udp_port, lawnmower_route  # noqa: E402
from udp_proxy import UdpProxy  # noqa: E402
from vlpa_bridge.builder import MissionOptions, build_mission  # noqa: E402
from vlpa_bridge.link import LinkConfig, MavlinkLink  # noqa: E402
from vlpa_bridge.wire import compare_wire, to_wire  # noqa: E402


def run_once(args, loss: float, mission, seed: int):
    vehicle = Vehicle(free_udp_port())
    proxy = UdpProxy(vehicle.port, seed=seed)
    config = LinkConfig(proxy.url, item_timeout_s=args.item_timeout, retries=args.retries,
                        link_timeout_s=5.0)
    sent = to_wire(mission)
    try:
        with MavlinkLink(config) as link:
            assert link.wait_connected(10.0), 'no heartbeat from the vehicle'
            if args.mode == 'readback':
                assert link.upload(mission).ok, 'the clean upload failed'
            proxy.loss, proxy.duplicate, proxy.reorder = loss, args.duplicate, args.reorder
            started = time.monotonic()
            if args.mode == 'readback':
                result = link.download()
                right = result.ok and compare_wire(sent, list(result.items), 'px4') is None
            else:
                result = link.upload(mission)
                time.sleep(0.3)   # the vehicle's event comes through a pipe
                got = vehicle.mission()
                right = got is not None and compare_wire(sent, got, 'px4') is None
            elapsed = time.monotonic() - started
    finally:
        proxy.close()
        vehicle.stop()
    return result, result.ok and not right, elapsed


def lawnmower_mission(rows: int, per_row: int):
    """A fly-around mission over a lawnmower route of rows x per_row points."""
    route = lawnmower_route(rows, per_row)
    return build_mission(HOME, route, list(range(5, len(route) - 1, 10)),
                         MissionOptions(home_alt_amsl_m=259.26, fly_around=True))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mode', choices=('upload', 'readback'), default='upload')
    parser.add_argument('--loss', type=float, nargs='+', default=[0.0, 0.2, 0.5])
    parser.add_argument('--duplicate', type=float, default=0.0)
    parser.add_argument('--reorder', type=float, default=0.0)
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--first-seed', type=int, default=0)
    parser.add_argument('--rows', type=int, default=2)
    parser.add_argument('--per-row', type=int, default=5)
    parser.add_argument('--item-timeout', type=float, default=0.25)
    parser.add_argument('--retries', type=int, default=5)
    parser.add_argument('--verbose', action='store_true', help='one line per seed')
    args = parser.parse_args()
    mission = lawnmower_mission(args.rows, args.per_row)
    print(f'{args.mode} of {len(to_wire(mission))} items, duplicate {args.duplicate}, reorder '
          f'{args.reorder}, item timeout {args.item_timeout} s, retries {args.retries}, '
          f'{args.seeds} seeds per loss level')
    print(f'{"loss":>6} {"success":>9} {"false successes":>16} {"median s":>9} {"max s":>7}  '
          'codes')
    for loss in args.loss:
        codes, false_successes, times = collections.Counter(), 0, []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            result, false_success, elapsed = run_once(args, loss, mission, seed)
            codes[result.code.name] += 1
            false_successes += false_success
            times.append(elapsed)
            if args.verbose:
                print(f'  loss {loss} seed {seed}: {result.code.name} in {elapsed:.1f} s: '
                      f'{result.message}', flush=True)
        print(f'{loss:>6.0%} {codes["SUCCESS"] / args.seeds:>9.0%} {false_successes:>16} '
              f'{statistics.median(times):>9.1f} {max(times):>7.1f}  {dict(codes)}',
              flush=True)


if __name__ == '__main__':
    main()
