"""A UDP proxy on loopback between a ground station (udpout to `port`) and a vehicle listening
on `vehicle_port`, in a thread. It records every datagram the ground station sent, and can
fault the link MockLink-style: each datagram, in either direction, is dropped with probability
`loss`, else held back behind the next one in its direction (reordered) with probability
`reorder`, else sent twice with probability `duplicate`.

A datagram's fate is drawn from its own generator, seeded with `seed`, the direction, the
MAVLink message it carries (without the header's sequence number, CRC and signature) and how
many times that message went that way before: not from timing. So a seed faults the mission
exchange the same way however the telemetry between its messages falls.
"""

import collections
import random
import select
import socket
import threading
import time

# a datagram held back for reordering goes out at the latest this long after it came
_HOLD_S = 0.05


class UdpProxy:

    def __init__(self, vehicle_port: int, *, loss: float = 0.0, duplicate: float = 0.0,
                 reorder: float = 0.0, seed: int = 0):
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(('127.0.0.1', 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind(('127.0.0.1', 0))
        self.port = self._front.getsockname()[1]
        self.url = f'udpout:127.0.0.1:{self.port}'
        self._vehicle = ('127.0.0.1', vehicle_port)
        self._ground = None
        self.loss, self.duplicate, self.reorder = loss, duplicate, reorder   # may change
        self._seed = seed
        self._seen = collections.Counter()
        self._held = {}   # socket -> (data, address, time held)
        self.sent: list[bytes] = []   # from the ground station, in arrival order
        self.counts = {'passed': 0, 'dropped': 0, 'duplicated': 0, 'reordered': 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='udp-proxy', daemon=True)
        self._thread.start()

    def replay(self, frames: list[bytes], gap_s: float = 0.001) -> None:
        """Send `frames` to the vehicle again, from the proxy's own address."""
        for frame in frames:
            self._back.sendto(frame, self._vehicle)
            time.sleep(gap_s)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self._front.close()
        self._back.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._front, self._back], [], [], 0.01)
            if self._front in ready:
                data, self._ground = self._front.recvfrom(65536)
                self.sent.append(data)
                self._forward(self._back, data, self._vehicle)
            if self._back in ready:
                data = self._back.recv(65536)
                if self._ground is not None:
                    self._forward(self._front, data, self._ground)
            now = time.monotonic()
            for out, (data, address, since) in list(self._held.items()):
                if now - since > _HOLD_S:
                    del self._held[out]
                    out.sendto(data, address)

    def _forward(self, out: socket.socket, data: bytes, address) -> None:
        loss, duplicate, reorder = self.loss, self.duplicate, self.reorder
        draw = self._draw(out is self._back, data)
        if draw < loss:
            self.counts['dropped'] += 1
            return
        held = self._held.pop(out, None)
        if draw < loss + reorder and held is None:
            self.counts['reordered'] += 1
            self._held[out] = (data, address, time.monotonic())
            return
        self.counts['passed'] += 1
        out.sendto(data, address)
        if draw >= 1.0 - duplicate:
            self.counts['duplicated'] += 1
            out.sendto(data, address)
        if held is not None:
            out.sendto(held[0], held[1])

    def _draw(self, upward: bool, data: bytes) -> float:
        if data[:1] == b'\xfd' and len(data) >= 10:      # MAVLink 2: from the system id on
            message = data[5:10 + data[1]]
        elif data[:1] == b'\xfe' and len(data) >= 6:     # MAVLink 1
            message = data[3:6 + data[1]]
        else:
            message = data
        key = (upward, message)
        self._seen[key] += 1
        return random.Random(f'{self._seed}/{upward}/{message.hex()}/{self._seen[key]}').random()
