"""A fake drone that timestamps every datagram in the kernel, on arrival.

Pacing is a property of the wire: the test process's own scheduling (it also
puts 1000 commands and decodes thousands of events) must not make two
datagrams look closer than they arrived. SO_TIMESTAMPNS has the kernel stamp
each datagram when it lands in the socket, whenever the test reads it.
"""

from __future__ import annotations

import socket
import struct
import threading

from tests.driver.stack import state_text

SO_TIMESTAMPNS = 35  # Linux <asm-generic/socket.h>; the socket module does not export it
TIMESPEC = struct.Struct("qq")


class StampedDrone:
    """Stands in for drone 1: answers `command` and reads, streams a landed drone's state, stamps arrivals."""

    def __init__(self, ip: str, driver_ip: str, port: int = 8889, state_port: int = 8890, bat: int = 55):
        self.driver = (driver_ip, state_port)
        self.bat = bat
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.bind((ip, port))
        self.sock.settimeout(0.05)
        self._arrivals: list[tuple[float, str]] = []  # (kernel receive time, Unix s; text)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._serve, daemon=True),
                         threading.Thread(target=self._stream, daemon=True)]
        for t in self._threads:
            t.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, ancdata, _, source = self.sock.recvmsg(2048, socket.CMSG_SPACE(TIMESPEC.size))
            except (socket.timeout, OSError):
                continue
            stamp = next((TIMESPEC.unpack(d[:TIMESPEC.size]) for level, kind, d in ancdata
                          if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS), None)
            assert stamp is not None, "no kernel timestamp on a datagram"
            text = data.decode(errors="replace")
            with self._lock:
                self._arrivals.append((stamp[0] + stamp[1] / 1e9, text))
            word = text.split()[0] if text.split() else ""
            if word.endswith("?"):
                self.sock.sendto(str(self.bat).encode(), source)
            elif word in ("command", "speed", "land", "stop", "emergency"):
                self.sock.sendto(b"ok", source)

    def _stream(self) -> None:
        while not self._stop.wait(0.1):
            try:
                self.sock.sendto(state_text(self.bat), self.driver)
            except OSError:
                return

    def times(self) -> list[float]:
        with self._lock:
            return [t for t, _ in self._arrivals]

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(1.0)
        self.sock.close()
