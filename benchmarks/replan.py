"""Benchmark, not a test: re-planning in flight against planning the mission again from scratch.

    vlpa bench replan [--runs 10] [--baseline-runs 5] [--seed 3] [--radius 25]

Starts `vlpa up` (every node its own process, over DDS on this host) with the MAVSDK vehicle of
the test suite on the bridge's link, plans the paper's instruction on a 512 px synthetic tile
with an upload, and steps the vehicle past its first target. Then, `--runs` times, a circle
obstacle comes in on `mission/replan` (on the path still to fly, away from the vehicle and the
targets), and the time from the request to its answer is taken: the answer comes once the new
mission is planned, written, uploaded, read back and verified on the vehicle, and the item to
continue from is current. Each run re-plans the mission the previous one put on the vehicle.
The baseline, in the same run: `plan_mission` with upload of the same tile and instruction
from scratch (perception, ordering, refinement, files, upload and verification).
"""

import argparse
import math
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import rclpy
import yaml
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import NavSatFix

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE / 'tests'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')  # as `vlpa up` sets it

from bridge.bridge_helpers import Vehicle, free_udp_port  # noqa: E402
from graph.graph_helpers import BOUNDS, PAPER_INSTRUCTION, plan, running_graph  # noqa: E402
from vlpa_bringup.graph import default_params_file  # noqa: E402
from vlpa_interfaces.action import PlanMission  # noqa: E402
from vlpa_interfaces.msg import (ErrorCode, GeoObstacle, GeoReference,  # noqa: E402
                                 MissionProgress, Route)
from vlpa_interfaces.srv import ReplanMission  # noqa: E402
from vlpa_perception.synthetic import make_tile  # noqa: E402
from vlpa_planning.conversions import georef_from_msg, path_to_pixels  # noqa: E402
from vlpa_planning.ros_common import LATCHED  # noqa: E402

SIZE_PX = 512


class Watcher:
    """The latest progress, fix and refined routes of the graph, on a spinning thread."""

    def __init__(self, node):
        self.progress = None
        self.fix = None
        self.routes = {}
        node.create_subscription(MissionProgress, 'mission/progress',
                                 lambda m: setattr(self, 'progress', m), 10)
        node.create_subscription(NavSatFix, 'vehicle/fix', lambda m: setattr(self, 'fix', m),
                                 qos_profile_sensor_data)
        node.create_subscription(Route, 'route/refined',
                                 lambda m: self.routes.__setitem__(m.mission_id, m), LATCHED)

    def wait(self, accept, what: str, timeout_s: float = 30.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = accept()
            if found:
                return found
            time.sleep(0.02)
        raise SystemExit(f'no {what} within {timeout_s} s')


def goal_for(folder: Path, seed: int) -> PlanMission.Goal:
    image, _truth = make_tile(seed=seed, size=SIZE_PX)
    path = folder / f'tile{seed}.png'
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    nw_lat, nw_lon, se_lat, se_lon = BOUNDS
    return PlanMission.Goal(
        instruction=PAPER_INSTRUCTION, image_path=str(path), upload=True,
        georef=GeoReference(nw_lat=nw_lat, nw_lon=nw_lon, se_lat=se_lat, se_lon=se_lon,
                            width_px=SIZE_PX, height_px=SIZE_PX))


def ahead(route: Route, done: set, radius_px: float):
    """(vehicle, obstacle centre) in pixels: the vehicle half-way along the first segment
    flown after its last done target, the obstacle on the path further on, at least 2.5 radii
    from the vehicle and from every target (so it buries none)."""
    georef = georef_from_msg(route.georef)
    pixels = path_to_pixels(route.path, georef, (route.home.latitude, route.home.longitude))
    visited = [route.target_pose_index[k] for k, i in enumerate(route.order) if i in done]
    start = max(visited)
    vehicle = tuple((a + b) / 2.0 for a, b in zip(pixels[start], pixels[start + 1]))
    keep_off = [vehicle] + [(t.x, t.y) for t in route.targets]
    for a, b in zip(pixels[start + 1:], pixels[start + 2:]):
        for f in (0.25, 0.5, 0.75):
            p = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
            if all(math.dist(p, q) > 2.5 * radius_px for q in keep_off):
                return vehicle, p
    raise SystemExit('no place on the path ahead for the obstacle: try another --seed')


def step_past_first_target(vehicle: Vehicle, watch: Watcher, mission_id: str) -> set:
    """Complete item after item, each once its progress came back, until a target is done."""
    reached = -1
    for _ in range(60):
        vehicle.command('complete')
        vehicle.wait_for('completed')
        progress = watch.wait(lambda: watch.progress if watch.progress is not None and
                              watch.progress.mission_id == mission_id and
                              watch.progress.last_reached_seq > reached else None,
                              f'progress past row {reached}')
        reached = progress.last_reached_seq
        if progress.targets_done:
            return set(progress.targets_done)
    raise SystemExit('no target done after 60 items')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--baseline-runs', type=int, default=5)
    parser.add_argument('--seed', type=int, default=3, help='synthetic tile seed')
    parser.add_argument('--radius', type=float, default=25.0, help='obstacle radius, m')
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix='vlpa_bench_replan_'))
    vehicle = Vehicle(free_udp_port())
    params = yaml.safe_load(open(default_params_file()))
    params['/**/bridge']['ros__parameters']['connection_url'] = vehicle.url
    # MAVSDK's MissionRawServer takes a fence (or rally) upload as the mission (see the e2e test)
    params['/**/bridge']['ros__parameters']['upload_fence'] = False
    params['/**/bridge']['ros__parameters']['upload_rally'] = False
    with open(folder / 'params.yaml', 'w') as f:
        yaml.safe_dump(params, f)
    try:
        with running_graph(folder, '--params', str(folder / 'params.yaml'),
                           '--output-root', str(folder)) as (_ns, node, _up, log):
            run(args, folder, vehicle, node, log)
    finally:
        vehicle.stop()


def run(args, folder: Path, vehicle: Vehicle, node, log: Path) -> None:
    goal = goal_for(folder, args.seed)
    baseline = []
    for k in range(args.baseline_runs):
        goal.output_dir = str(folder / f'plan{k}')
        started = time.monotonic()
        result, _feedback = plan(node, goal)
        baseline.append(time.monotonic() - started)
        if result.error.code != ErrorCode.SUCCESS:
            raise SystemExit(f'plan_mission failed: {result.error.name} {result.error.message}'
                             f'\n{log.read_text()[-3000:]}')
    mission_id = result.mission_id
    watch = Watcher(node)
    client = node.create_client(ReplanMission, 'mission/replan')
    spinning = threading.Event()

    def spin():
        while not spinning.is_set():
            rclpy.spin_once(node, timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        route = watch.wait(lambda: watch.routes.get(mission_id), 'refined route')
        done = step_past_first_target(vehicle, watch, mission_id)
        georef = georef_from_msg(route.georef)
        radius_px = args.radius / min(georef.metres_per_pixel())
        at, centre = ahead(route, done, radius_px)
        lat, lon = georef.pixel_to_latlon(*at)
        vehicle.command(f'goto {lat} {lon}')
        watch.wait(lambda: watch.fix is not None and abs(watch.fix.latitude - lat) < 1e-7,
                   'the vehicle at its new place')
        c_lat, c_lon = georef.pixel_to_latlon(*centre)
        obstacle = GeoObstacle(label='crane', latitudes=[c_lat], longitudes=[c_lon],
                               radius_m=args.radius)
        assert client.wait_for_service(timeout_sec=30.0), 'mission/replan not served'
        times, planning = [], []
        flying = mission_id
        for _ in range(args.runs):
            watch.wait(lambda: watch.progress is not None and
                       watch.progress.mission_id == flying, f'progress of {flying}')
            started = time.monotonic()
            future = client.call_async(ReplanMission.Request(
                mission_id=flying, obstacles=[obstacle],
                progress_stamp=watch.progress.header.stamp))
            while not future.done():
                time.sleep(0.001)
            times.append(time.monotonic() - started)
            response = future.result()
            if response.error.code != ErrorCode.SUCCESS or not response.uploaded:
                raise SystemExit(f'replan failed: {response.error.name} '
                                 f'{response.error.message}\n{log.read_text()[-3000:]}')
            planning.append(response.route.planning_time_s)
            flying = response.new_mission_id
    finally:
        spinning.set()
        spinner.join()
    print(f'{SIZE_PX} px tile (synthetic seed {args.seed}), {len(route.order)} targets, '
          f'{len(done)} done, the paper\'s instruction; obstacle: a {args.radius:g} m circle on '
          f'the path ahead; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
    print(f'{"":44} {"median s":>9} {"min s":>7} {"max s":>7} {"runs":>5}')
    for name, values in (('obstacle in -> new mission verified, current', times),
                         ('  of which planning (mission node)', planning),
                         ('baseline: plan_mission + upload, scratch', baseline)):
        print(f'{name:44} {statistics.median(values):>9.3f} {min(values):>7.3f} '
              f'{max(values):>7.3f} {len(values):>5}')


if __name__ == '__main__':
    main()
