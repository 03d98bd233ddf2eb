"""Test helpers of the bridge: a MAVSDK vehicle in its own process, free ports, a route."""

import json
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from vlpa_bridge.wire import WireItem

VEHICLE_SCRIPT = Path(__file__).with_name('vehicle_sim.py')
_ports_used = set()


def free_udp_port(kind=socket.SOCK_DGRAM) -> int:
    """A UDP (or with SOCK_STREAM, TCP) port free now and not handed out before in this
    session."""
    while True:
        with socket.socket(socket.AF_INET, kind) as sock:
            sock.bind(('127.0.0.1', 0))
            port = sock.getsockname()[1]
        if port not in _ports_used:
            _ports_used.add(port)
            return port


class Vehicle:
    """The vehicle process, its JSON event stream, and its stdin commands."""

    def __init__(self, port: int, scheme: str = 'udpin'):
        self.port = port
        self.url = f'{"udpout" if scheme == "udpin" else "tcp"}:127.0.0.1:{port}'
        self.process = subprocess.Popen(
            [sys.executable, str(VEHICLE_SCRIPT), str(port), '--scheme', scheme],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self.events: list[dict] = []
        self._new = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.wait_for('ready', timeout=10.0)

    def _read(self):
        for line in self.process.stdout:
            event = json.loads(line)
            self.events.append(event)
            self._new.put(event)

    def wait_for(self, name: str, timeout: float = 5.0, where=lambda e: True) -> dict:
        """The next event called `name` (matching `where`), or fail after `timeout`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                event = self._new.get(timeout=deadline - time.monotonic())
            except queue.Empty:
                break
            if event['event'] == name and where(event):
                return event
        raise AssertionError(f'vehicle sent no {name!r} event within {timeout} s; '
                             f'events: {[e["event"] for e in self.events]}')

    def mission(self) -> list[WireItem] | None:
        """The mission the vehicle last took whole, or None."""
        taken = [e for e in self.events if e['event'] == 'mission' and e['result'] == 'SUCCESS']
        if not taken:
            return None
        return [WireItem(*(item[name] for name in WireItem._fields))
                for item in taken[-1]['items']]

    def command(self, text: str) -> None:
        self.process.stdin.write(text + '\n')
        self.process.stdin.flush()

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(5)

    def stop(self) -> None:
        if self.process.poll() is None:
            try:
                self.command('quit')
                self.process.wait(3)
            except (OSError, subprocess.TimeoutExpired):
                self.kill()


HOME = (42.8802617, -85.4136781)


def lawnmower_route(rows: int = 11, per_row: int = 10) -> list[tuple[float, float]]:
    """A planned-route stand-in: home, then rows x per_row vertices ~15 m apart, then home."""
    route = [HOME]
    for r in range(rows):
        columns = range(per_row) if r % 2 == 0 else reversed(range(per_row))
        route += [(HOME[0] - 0.0003 - r * 0.00013, HOME[1] + 0.0002 + c * 0.00018)
                  for c in columns]
    return route + [HOME]
