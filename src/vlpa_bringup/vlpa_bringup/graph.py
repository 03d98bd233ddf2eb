"""Start, watch and stop the vlpa node graph: one OS process per node, no `launch` needed.

Plain Python (no rclpy): readiness is checked by the caller, which owns a ROS context.
"""
import ctypes
import json
import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

log = logging.getLogger('vlpa.graph')

_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph, run as `python -m module` so no install layout is assumed.

    `args` are extra ROS arguments of this node only (after the shared ones). `publishes` are
    the topics it publishes, relative to the graph's namespace: a recorder must be subscribed to
    all of them before a recorded mission starts, which discovery alone cannot tell.
    """

    name: str
    module: str
    args: tuple[str, ...] = ()
    publishes: tuple[str, ...] = ()


NODES = (
    NodeSpec('pointing', 'vlpa_perception.pointing_node', publishes=('scene', 'scene/progress')),
    NodeSpec('tsp', 'vlpa_planning.tsp_node', publishes=('route/ordered',)),
    NodeSpec('astar', 'vlpa_planning.astar_node',
             publishes=('route/refined', 'path', 'grid', 'markers')),
    NodeSpec('bridge', 'vlpa_bridge.bridge_node',
             publishes=('mission/status', 'mission/progress', 'vehicle/fix', 'vehicle/home',
                        'vehicle/state')),
    NodeSpec('mission', 'vlpa_bringup.mission_node',
             publishes=('mission_request', 'mission/active', 'route/refined')),
)


def output_roots_args(roots: list[str], image_roots: list[str] = ()) -> tuple[str, ...]:
    """Node arguments that confine mission folders to `roots` and the images read to
    `image_roots` (none: the nodes' defaults)."""
    args: tuple[str, ...] = ()
    for name, folders in (('output_roots', roots), ('image_roots', image_roots)):
        if folders:
            args += ('-p', f'{name}:={json.dumps([os.path.abspath(r) for r in folders])}')
    return args


def recorder(bag_dir: str) -> NodeSpec:
    """The rosbag2 recorder of every topic under the graph's namespace, into `bag_dir`."""
    return NodeSpec('recorder', 'vlpa_bringup.bag.recorder_node',
                    ('-p', f'output:={os.path.abspath(bag_dir)}'))


def default_params_file() -> str:
    """The graph's parameter file: installed share/ first, the source tree second."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('vlpa_bringup'), 'config', 'vlpa.yaml')
        if os.path.exists(path):
            return path
    except (ImportError, LookupError):
        pass
    return os.path.join(os.path.dirname(__file__), '..', 'config', 'vlpa.yaml')


def _die_with_parent():
    """Child pre-exec: get SIGTERM if the supervisor dies, so no node is ever orphaned."""
    libc = ctypes.CDLL('libc.so.6', use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class _Child:
    spec: NodeSpec
    process: subprocess.Popen | None = None
    restarts: list[float] = field(default_factory=list)


class GraphError(RuntimeError):
    """A node kept dying, or the graph could not start."""


class Supervisor:
    """Runs every node, restarts one that dies (bounded), stops them all on request.

    A node that exits more than `max_restarts` times within `restart_window_s` makes `poll()`
    raise GraphError: the caller stops the graph and exits non-zero.
    """

    def __init__(self, namespace: str = '/vlpa', params_file: str | None = None,
                 nodes: tuple[NodeSpec, ...] = NODES, extra_args: tuple[str, ...] = (),
                 max_restarts: int = 3, restart_window_s: float = 60.0):
        self.namespace = namespace if namespace.startswith('/') else '/' + namespace
        self.params_file = params_file or default_params_file()
        self.extra_args = extra_args
        self.max_restarts = max_restarts
        self.restart_window_s = restart_window_s
        self._children = [_Child(spec) for spec in nodes]

    @property
    def node_names(self) -> list[str]:
        """Fully qualified names of the nodes, as discovery reports them."""
        return [f'{self.namespace.rstrip("/")}/{c.spec.name}' for c in self._children]

    @property
    def publishes(self) -> dict[str, list[str]]:
        """The topics each supervised node publishes (absolute), by its absolute name."""
        ns = self.namespace.rstrip('/')
        return {f'{ns}/{c.spec.name}': [f'{ns}/{topic}' for topic in c.spec.publishes]
                for c in self._children}

    @property
    def pids(self) -> dict[str, int]:
        """The process id of each running node, by its short name (for memory checks)."""
        return {c.spec.name: c.process.pid for c in self._children if c.process}

    @property
    def topics(self) -> list[str]:
        """Every topic the supervised nodes publish, absolute."""
        return [topic for topics in self.publishes.values() for topic in topics]

    def command(self, spec: NodeSpec) -> list[str]:
        return [sys.executable, '-m', spec.module, '--ros-args',
                '-r', f'__ns:={self.namespace}', '-r', f'__node:={spec.name}',
                '--params-file', self.params_file, *self.extra_args, *spec.args]

    def _spawn(self, child: _Child) -> None:
        # Own session: a Ctrl-C on the terminal reaches the supervisor only, which stops the
        # nodes itself (and does not mistake their exits for crashes).
        child.process = subprocess.Popen(self.command(child.spec), preexec_fn=_die_with_parent,
                                         start_new_session=True)
        log.info('started %s (pid %d)', child.spec.name, child.process.pid)

    def start(self) -> None:
        if not os.path.exists(self.params_file):
            raise GraphError(f'parameter file not found: {self.params_file}')
        for child in self._children:
            self._spawn(child)

    def poll(self) -> None:
        """Restart any node that exited; raise GraphError when one keeps dying."""
        now = time.monotonic()
        for child in self._children:
            code = child.process.poll() if child.process else None
            if code is None:
                continue
            child.restarts = [t for t in child.restarts if now - t < self.restart_window_s]
            if len(child.restarts) >= self.max_restarts:
                raise GraphError(
                    f'node {child.spec.name} exited with code {code} '
                    f'{len(child.restarts) + 1} times within {self.restart_window_s:.0f} s')
            child.restarts.append(now)
            log.warning('node %s exited with code %d; restarting (%d/%d)', child.spec.name,
                        code, len(child.restarts), self.max_restarts)
            self._spawn(child)

    def stop(self, timeout_s: float = 8.0) -> None:
        """SIGINT every node, then SIGTERM, then SIGKILL, within `timeout_s` in all."""
        alive = [c for c in self._children if c.process and c.process.poll() is None]
        for sig, share in ((signal.SIGINT, 0.6), (signal.SIGTERM, 0.3), (signal.SIGKILL, 0.1)):
            for child in alive:
                if child.process.poll() is None:
                    if sig != signal.SIGINT:
                        log.warning('node %s did not stop; sending %s', child.spec.name,
                                    signal.Signals(sig).name)
                    child.process.send_signal(sig)
            deadline = time.monotonic() + timeout_s * share
            while time.monotonic() < deadline and any(c.process.poll() is None for c in alive):
                time.sleep(0.05)
            alive = [c for c in alive if c.process.poll() is None]
            if not alive:
                break
        for child in self._children:
            if child.process:
                child.process.wait()
        log.info('all nodes stopped')
