"""`vlpa replan`: re-plan the mission the vehicle flies through the running graph's
`mission/replan` (the mission node), with new obstacles and targets dropped.

    vlpa replan [--mission ID] [--circle LAT,LON,RADIUS_M ...] [--polygon "LAT,LON LAT,LON ..."
                ...] [--drop INDEX ...] [--namespace NS] [--timeout S]

Without --mission, the mission the bridge reports progress of, re-planned from that progress
or a newer one (the mission node waits to hear it). Prints the new mission and the row the
vehicle continues from; exits 1 with the error code when the re-plan fails, 2 on
arguments it cannot read.
"""
import sys
import threading
import time

PROGRESS_WAIT_S = 10.0  # progress comes every second in flight; discovery takes seconds


def parse_obstacles(circles, polygons) -> list:
    """GeoObstacle messages of `--circle LAT,LON,RADIUS_M` and `--polygon "LAT,LON LAT,LON
    ..."` texts; ValueError naming the text it cannot read (the values themselves are the
    service's to check)."""
    from vlpa_interfaces.msg import GeoObstacle
    obstacles = []
    for text in circles:
        try:
            lat, lon, radius = (float(v) for v in text.split(','))
        except ValueError:
            raise ValueError(f'--circle {text!r}: expected LAT,LON,RADIUS_M') from None
        obstacles.append(GeoObstacle(label='circle', latitudes=[lat], longitudes=[lon],
                                     radius_m=radius))
    for text in polygons:
        try:
            vertices = [tuple(float(v) for v in pair.split(',')) for pair in text.split()]
            if any(len(v) != 2 for v in vertices):
                raise ValueError
        except ValueError:
            raise ValueError(f'--polygon {text!r}: expected "LAT,LON LAT,LON LAT,LON ..."') \
                from None
        obstacles.append(GeoObstacle(label='polygon', latitudes=[v[0] for v in vertices],
                                     longitudes=[v[1] for v in vertices]))
    return obstacles


def main(args, stop: threading.Event) -> int:
    from vlpa_interfaces.msg import ErrorCode, MissionProgress
    from vlpa_interfaces.srv import ReplanMission

    from vlpa_bringup.ros_session import RosSession
    try:
        obstacles = parse_obstacles(args.circle, args.polygon)
    except ValueError as exc:
        print(f'vlpa replan: {exc}', file=sys.stderr)
        return 2
    with RosSession(args.namespace) as session:
        mission_id, seen = args.mission, None
        if not mission_id:
            progress = []
            session.node.create_subscription(MissionProgress, 'mission/progress',
                                             progress.append, 10)
            deadline = time.monotonic() + PROGRESS_WAIT_S
            while not progress and time.monotonic() < deadline and not stop.is_set():
                session.executor.spin_once(timeout_sec=0.1)
            if not progress or not progress[-1].mission_id:
                print(f'vlpa replan: no mission flies (no mission/progress in {args.namespace} '
                      f'within {PROGRESS_WAIT_S:g} s): give --mission', file=sys.stderr)
                return 1
            mission_id, seen = progress[-1].mission_id, progress[-1].header.stamp
        client = session.node.create_client(ReplanMission, 'mission/replan')
        if not client.wait_for_service(timeout_sec=10.0):
            print(f'vlpa replan: no mission/replan in {args.namespace} (is `vlpa up` running?)',
                  file=sys.stderr)
            return 1
        request = ReplanMission.Request(mission_id=mission_id, obstacles=obstacles,
                                        drop_targets=args.drop)
        if seen is not None:  # the mission node re-plans from this progress or a newer one
            request.progress_stamp = seen
        future = client.call_async(request)
        deadline = time.monotonic() + args.timeout
        while not future.done() and time.monotonic() < deadline and not stop.is_set():
            session.executor.spin_once(timeout_sec=0.1)
        if not future.done():
            print(f'vlpa replan: no answer from mission/replan within {args.timeout:g} s',
                  file=sys.stderr)
            return 1
        response = future.result()
    if response.error.code != ErrorCode.SUCCESS:
        print(f'vlpa replan: {response.error.name}: {response.error.message}', file=sys.stderr)
        return 1
    route = response.route
    done = f'targets {list(response.targets_done)} done, ' if response.targets_done else ''
    then = (f'uploaded and verified: the vehicle goes on at row {response.continue_item}'
            if response.uploaded else f'written, not uploaded (replan_confirm): upload it '
            f'with row {response.continue_item} current to fly it')
    print(f'mission {mission_id} re-planned as {response.new_mission_id}: {done}targets '
          f'{list(route.order)} from the vehicle, {route.length_m / 1000:.2f} km; {then}')
    print(response.error.message)
    return 0
