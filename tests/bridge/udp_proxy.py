"""A UDP proxy on loopback between a ground station (udpout to `port`) and a vehicle listening
on `vehicle_port`, in a thread. It records every datagram the ground station sent."""

import select
import socket
import threading
import time


class UdpProxy:

    def __init__(self, vehicle_port: int):
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(('127.0.0.1', 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind(('127.0.0.1', 0))
        self.port = self._front.getsockname()[1]
        self.url = f'udpout:127.0.0.1:{self.port}'
        self._vehicle = ('127.0.0.1', vehicle_port)
        self._ground = None
        self.sent: list[bytes] = []   # from the ground station, in arrival order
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
            ready, _, _ = select.select([self._front, self._back], [], [], 0.05)
            if self._front in ready:
                data, self._ground = self._front.recvfrom(65536)
                self.sent.append(data)
                self._back.sendto(data, self._vehicle)
            if self._back in ready:
                data = self._back.recv(65536)
                if self._ground is not None:
                    self._front.sendto(data, self._ground)
