"""What every vlpa node shares: how it runs, the latched QoS, how it subscribes to a pipeline
topic, the planning grid parameters, how a failing stage becomes its error code."""
import contextlib
import signal
import socket
import threading
import time
import traceback

import rclpy
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from vlpa_interfaces.msg import ActiveMissions, ErrorCode, PlanningGrid

from vlpa_planning.conversions import (MIN_ORBIT_RADIUS_M, PlanningFrame, error,
                                       frame_from_msg, georef_from_msg, grid_to_msg,
                                       obstacle_grid, planning_frame)
from vlpa_planning.errors import PlanningError
from vlpa_planning.inflight import RUN, InFlightGate

# State-like outputs (scene, routes, path, grid, mission status): late joiners and RViz get the
# latest ones. Depth 10 keeps the last few missions when several run at once.
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Progress told in bursts (an area's windows, the action's feedback): deep enough that a reader
# busy for a moment still gets every report (with depth 10, one window of 16 went missing
# under load).
PROGRESS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


_KEEP_SOURCES = 256


class PipelineSubscription:
    """A latched subscription to a stage's input that works only on missions still in flight
    (vlpa_planning.inflight): a restarted or stalled node finishes the missions running, and
    never re-plans or re-uploads finished, timed-out or canceled ones."""

    def __init__(self, node: Node, msg_type, topic: str, callback, callback_group=None):
        self._node = node
        self._callback = callback
        self._lock = threading.Lock()
        self._gate = InFlightGate(time.time_ns())
        self._sources: dict[str, int] = {}  # mission id -> its latest message's timestamp
        # The same callback group as the input, so a released message never runs beside it.
        node.create_subscription(ActiveMissions, 'mission/active', self._on_active, LATCHED,
                                 callback_group=callback_group)
        node.create_subscription(msg_type, topic, self._on_message, LATCHED,
                                 callback_group=callback_group)
        node.create_timer(0.5, self._on_tick, callback_group=callback_group)

    def in_flight(self, mission_id: str) -> bool:
        """Whether a mission this subscription took may still be in flight (long work on it
        stops once mission/active says it ended)."""
        with self._lock:
            return self._gate.in_flight(mission_id, self._sources.get(mission_id, 0))

    def _on_message(self, msg, info) -> None:
        source_ns = info.get('source_timestamp') or 0
        with self._lock:
            self._sources[msg.mission_id] = source_ns
            while len(self._sources) > _KEEP_SOURCES:
                del self._sources[next(iter(self._sources))]
            verdicts = self._gate.admit(msg.mission_id, source_ns, msg, time.time_ns())
            if not verdicts:
                self._node.get_logger().info(
                    f'mission {msg.mission_id}: waiting for mission/active to say whether it '
                    'is still in flight')
        self._carry_out(verdicts)

    def _on_active(self, msg: ActiveMissions, info) -> None:
        with self._lock:
            verdicts = self._gate.update(msg.mission_ids, info.get('source_timestamp') or 0,
                                         msg.abandoned_ids, time.time_ns())
        self._carry_out(verdicts)

    def _on_tick(self) -> None:
        with self._lock:
            verdicts = self._gate.expire(time.time_ns()) if self._gate.held else []
        self._carry_out(verdicts)

    def _carry_out(self, verdicts) -> None:
        for verdict in verdicts:
            if verdict.action == RUN:
                if verdict.reason != 'live':
                    doing = 'resuming' if verdict.reason.startswith('latched') else 'working on it'
                    self._node.get_logger().info(f'mission {verdict.mission_id}: {doing} '
                                                 f'({verdict.reason})')
                self._callback(verdict.item)
            else:
                self._node.get_logger().info(f'mission {verdict.mission_id}: not worked on: '
                                             f'{verdict.reason}')


def spin(node_class, args=None, threads: int = 1) -> None:
    """Run one node until Ctrl-C, SIGTERM or shutdown, then destroy it and shut rclpy down.

    `threads` > 1 runs its callbacks on a multi-threaded executor (long work in one callback
    group does not block the others). On SIGINT/SIGTERM a node's `before_shutdown()`, where it
    has one, runs first, while it can still answer (the mission node ends its goals).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None

    def stop():
        if node is not None and hasattr(node, 'before_shutdown'):
            node.before_shutdown()
        rclpy.try_shutdown()

    with _on_stop_signal(stop):
        try:
            node = node_class()
            executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else \
                SingleThreadedExecutor()
            executor.add_node(node)
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except Exception:
            if rclpy.ok():  # else a callback was still publishing when the stop came
                raise
        finally:
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()


@contextlib.contextmanager
def _on_stop_signal(stop):
    """Call stop() in a thread of its own at the first SIGINT or SIGTERM.

    Python runs a signal handler only when the main thread is back in the interpreter, and the
    executor's main thread can wait in rcl_wait indefinitely (a node without timers did not stop
    on Ctrl-C). The interpreter's C handler also writes the signal to a wakeup fd at once; a
    thread waiting on that fd calls stop(), and the executor keeps spinning to send what the
    node answers before it stops."""
    receiver, sender = socket.socketpair()
    sender.setblocking(False)
    previous = {signum: signal.signal(signum, lambda _signum, _frame: None)
                for signum in (signal.SIGINT, signal.SIGTERM)}
    previous_fd = signal.set_wakeup_fd(sender.fileno(), warn_on_full_buffer=False)

    def wait_for_signal():
        try:
            if receiver.recv(1):
                stop()
        except OSError:   # closed: the node ended without a signal
            pass
    threading.Thread(target=wait_for_signal, name='stop-signal', daemon=True).start()
    try:
        yield
    finally:
        signal.set_wakeup_fd(previous_fd)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        sender.close()
        receiver.shutdown(socket.SHUT_RDWR)
        receiver.close()


def declare_grid_parameters(node: Node) -> None:
    """The grid parameters the TSP and A* nodes share (the YAML's `/**` section)."""
    node.declare_parameter('cell_size_px', 5.0, ParameterDescriptor(
        description='Planning grid cell size, tile pixels',
        floating_point_range=[FloatingPointRange(from_value=1.0, to_value=50.0)]))
    node.declare_parameter('safety_margin_m', 5.0, ParameterDescriptor(
        description='Clearance added around every obstacle, metres',
        floating_point_range=[FloatingPointRange(from_value=0.0, to_value=200.0)]))
    node.declare_parameter('obstacle_radius_px', 28.0, ParameterDescriptor(
        description='Radius of an obstacle known only as a point (no region), pixels',
        floating_point_range=[FloatingPointRange(from_value=1.0, to_value=500.0)]))


def declare_orbit_parameter(node: Node) -> None:
    """min_orbit_radius_m, shared by the A* node and the mission node's re-planning."""
    node.declare_parameter('min_orbit_radius_m', MIN_ORBIT_RADIUS_M, ParameterDescriptor(
        description='Smallest orbit radius the vehicle flies, m: an orbit whose circle would '
                    'cross an obstacle is flown smaller, down to this, or its target is flown '
                    'over (fixed wings: their loiter radius)',
        floating_point_range=[FloatingPointRange(from_value=0.5, to_value=1000.0)]))


def frame_of(node: Node, msg, places: dict) -> PlanningFrame:
    """The planning frame of a Scene or Route under the node's grid parameters, reaching
    `places` (conversions.planning_frame): the grid a route carries (route/ordered: the tsp
    node's) when it was built with the same parameters and reaches them, else one built here."""
    get = node.get_parameter
    cell, margin, radius = (get(name).value for name in
                            ('cell_size_px', 'safety_margin_m', 'obstacle_radius_px'))
    carried = getattr(msg, 'grid', None)
    if carried is not None and carried.rows and \
            (carried.cell_px, carried.safety_margin_m, carried.obstacle_radius_px) == \
            (cell, margin, radius):
        frame = frame_from_msg(carried, georef_from_msg(msg.georef).metres_per_pixel())
        if all(frame.grid.in_map(*p) for p in frame.on_grid(places.values())):
            return frame
    return planning_frame(obstacle_grid(msg, cell, margin, radius), places)


def frame_msg(node: Node, frame: PlanningFrame) -> PlanningGrid:
    """The frame's grid as a message, with the node's grid parameters."""
    get = node.get_parameter
    return grid_to_msg(frame, get('safety_margin_m').value, get('obstacle_radius_px').value)


def stage_error(node: Node, mission_id: str, stage: str, exc: Exception) -> ErrorCode:
    """The ErrorCode of a stage that raised: a PlanningError keeps its code; anything else is
    a bug, logged with its traceback and answered UNKNOWN, so no input can kill the node."""
    if isinstance(exc, PlanningError):
        return error(exc.code, exc.message)
    node.get_logger().error(f'mission {mission_id}: {stage}: {traceback.format_exc()}')
    return error(ErrorCode.UNKNOWN, f'{stage} failed: {exc!r}')
