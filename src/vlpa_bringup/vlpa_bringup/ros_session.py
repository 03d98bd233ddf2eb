"""The command line's own short-lived ROS context: discovery checks and action calls."""
import os
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import NodeNameNonExistentError
from rclpy.signals import SignalHandlerOptions

from vlpa_bringup.graph import GraphError


class RosSession:
    """rclpy initialised without its signal handlers (the CLI handles SIGINT/SIGTERM)."""

    def __init__(self, namespace: str):
        self.namespace = namespace
        self.node = None
        self.executor = None

    def __enter__(self):
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'vlpa_cli_{os.getpid()}', namespace=self.namespace)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        return self

    def __exit__(self, *_exc):
        # The executor's wait holds the handles of what it waits on while it is suspended:
        # shut down, it lets go now, so what was destroyed is destroyed here and not whenever
        # the garbage collector reaches it (once inside a later test, where Fast DDS deadlocked
        # deleting an action client's reader).
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()

    def visible_nodes(self) -> set[str]:
        return {f'{ns.rstrip("/")}/{name}'
                for name, ns in self.node.get_node_names_and_namespaces()}

    def _not_ready(self, node: str, topics: list[str], visible: set[str]) -> str | None:
        """Why `node` is not ready: not discoverable, or not yet publishing its topics (a node
        creates them once it has set up, e.g. after loading its compiled kernels)."""
        namespace, _, name = node.rpartition('/')
        if node not in visible:
            return f'{node} (not discoverable)'
        try:
            published = {t for t, _ in self.node.get_publisher_names_and_types_by_node(
                name, namespace or '/')}
        except NodeNameNonExistentError:
            return f'{node} (not discoverable)'
        missing = [t for t in topics if t not in published]
        return f'{node} (no {", ".join(missing)} yet)' if missing else None

    def _wait(self, supervisor, stop, timeout_s: float, missing, what: str) -> None:
        """Poll `missing()` (a list of what is not there yet) until it is empty, watching the
        supervised nodes; GraphError naming what is missing after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while not stop.is_set():
            supervisor.poll()
            absent = missing()
            if not absent:
                return
            if time.monotonic() > deadline:
                raise GraphError(f'{what} after {timeout_s:.0f} s: {", ".join(absent)}')
            self.executor.spin_once(timeout_sec=0.2)

    def wait_for_nodes(self, supervisor, stop, timeout_s: float) -> None:
        """Block until every supervised node is discoverable and publishes the topics it
        declares; GraphError after timeout_s."""
        def not_ready() -> list[str]:
            visible = self.visible_nodes()
            return [why for why in (self._not_ready(node, topics, visible)
                                    for node, topics in supervisor.publishes.items()) if why]
        self._wait(supervisor, stop, timeout_s, not_ready, 'nodes not ready')

    def wait_for_recorder(self, supervisor, stop, timeout_s: float,
                          name: str = 'recorder') -> None:
        """Block until the recorder subscribes to every topic the supervised nodes publish (and
        any other published in the namespace), so that what a mission publishes next is in the
        bag; GraphError after timeout_s."""
        prefix = self.namespace.rstrip('/') + '/'

        def unsubscribed() -> list[str]:
            topics = set(supervisor.topics) | {
                t for t, _ in self.node.get_topic_names_and_types()
                if t.startswith(prefix) and '/_' not in t
                and self.node.get_publishers_info_by_topic(t)}
            return sorted(t for t in topics if not any(
                info.node_name == name for info in self.node.get_subscriptions_info_by_topic(t)))
        self._wait(supervisor, stop, timeout_s, unsubscribed,
                   'the recorder is not subscribed to these topics')
