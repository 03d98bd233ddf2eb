"""`vlpa watch`: the vehicle's progress through its mission, printed live, a line per change.

Reads the bridge's `mission/progress`, `mission/status` and `vehicle/state` in the graph's
namespace; stops on Ctrl-C, after `--count` lines, or after `--timeout` seconds.
"""
import math
import threading

from rclpy.qos import QoSProfile

from vlpa_planning.ros_common import LATCHED

_STATES = {0: 'idle', 1: 'files written', 2: 'uploading', 3: 'uploaded and verified',
           4: 'active', 5: 'failed'}


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return '?'
    minutes, secs = divmod(int(round(seconds)), 60)
    return f'{minutes} min {secs:02d} s' if minutes else f'{secs} s'


def format_progress(msg) -> str:
    """One line for a MissionProgress."""
    where = f'row {msg.current_seq}/{msg.item_count}'
    if msg.target_count:
        where += f', targets {len(msg.targets_done)}/{msg.target_count} done'
        where += f', next target {msg.next_target}' if msg.next_target >= 0 else ', all done'
    return (f'progress {msg.mission_id or "(no verified mission)"}: {where}; '
            f'{msg.distance_flown_m / 1000:.2f} km flown, '
            f'{msg.distance_remaining_m / 1000:.2f} km left, ~{_duration(msg.time_remaining_s)}')


def format_status(msg) -> str:
    """One line for a MissionStatus."""
    line = f'mission {msg.mission_id or "-"}: {_STATES.get(msg.state, msg.state)}'
    line += '' if msg.link_up else ' (no vehicle link)'
    if msg.error.code:
        line += f': {msg.error.name} {msg.error.message}'
    return line


def format_state(msg) -> str:
    """One line for a VehicleState."""
    if not msg.link_up:
        return 'vehicle: link down'
    return (f'vehicle: {"armed" if msg.armed else "disarmed"}, mode {msg.mode}, '
            f'row {msg.current_seq}')


def main(args, stop: threading.Event) -> int:
    """Print lines until `stop` is set, `args.count` lines are printed or `args.timeout`
    seconds have passed."""
    from vlpa_interfaces.msg import MissionProgress, MissionStatus, VehicleState

    from vlpa_bringup.ros_session import RosSession
    printed = [0]
    last = {}

    def show(kind: str, line: str) -> None:
        if last.get(kind) == line:
            return
        last[kind] = line
        print(line, flush=True)
        printed[0] += 1
        if args.count and printed[0] >= args.count:
            stop.set()

    with RosSession(args.namespace) as session:
        node = session.node
        node.create_subscription(MissionStatus, 'mission/status',
                                 lambda m: show('status', format_status(m)), LATCHED)
        node.create_subscription(VehicleState, 'vehicle/state',
                                 lambda m: show('state', format_state(m)), LATCHED)
        node.create_subscription(MissionProgress, 'mission/progress',
                                 lambda m: show('progress', format_progress(m)),
                                 QoSProfile(depth=10))
        if args.timeout > 0:
            timer = threading.Timer(args.timeout, stop.set)
            timer.daemon = True
            timer.start()
        while not stop.is_set():
            session.executor.spin_once(timeout_sec=0.1)
    return 0
