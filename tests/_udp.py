"""A UDP receiver on 127.0.0.1 collecting datagrams in a thread, for the sink tests."""

from __future__ import annotations

import socket
import threading
import time


class Receiver:
    """Collects ``(arrival perf_counter, datagram)`` until :meth:`stop`."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.got: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.got.append((time.perf_counter(), data))

    def __enter__(self) -> Receiver:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self, linger: float = 0.2) -> list[tuple[float, bytes]]:
        time.sleep(linger)
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2)
        self.sock.close()
        return self.got


def decode(dgram: bytes) -> list[tuple[str, list]]:
    """``[(address, params)]`` of an OSC packet (bundle or message), with python-osc."""
    from pythonosc.osc_packet import OscPacket

    return [(m.message.address, list(m.message.params)) for m in OscPacket(dgram).messages]
