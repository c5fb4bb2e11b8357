"""The one fake UDP drone: a socket standing in for a Tello, for tests and benchmarks that need no sim."""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Mapping

from common import sdk
from common.addressing import drone_address
from tests.support.wait import wait_until

SO_TIMESTAMPNS = 35  # Linux <asm-generic/socket.h>; the socket module does not export it
TIMESPEC = struct.Struct("qq")
ALWAYS_ANSWERED = ("command", "speed", "land", "stop", "emergency")


def state_text(bat: int, h: int = 0, counter: int = 0) -> bytes:
    """A still drone's state line at height `h`; `time` carries `counter`, so a frame can be told apart."""
    values: dict[str, float] = {
        "pitch": 0,
        "roll": 0,
        "yaw": 0,
        "vgx": 0,
        "vgy": 0,
        "vgz": 0,
        "templ": 60,
        "temph": 62,
        "tof": h + 10,
        "h": h,
        "bat": bat,
        "baro": 100.0,
        "time": counter,
        "agx": 0.0,
        "agy": 0.0,
        "agz": -1000.0,
    }
    return sdk.format_state_text(values)


class FakeDrone:
    """A UDP socket on `ip` standing in for one drone: answers reads and commands, streams state.

    Every datagram is recorded twice: with the kernel's arrival stamp (Unix s,
    SO_TIMESTAMPNS), so that the test process's own scheduling never makes two
    datagrams look closer than they arrived on the wire, and with
    time.perf_counter_ns() on arrival, the clock a benchmark's puts use.

    State goes to (`driver_ip`, `state_port`) from the start; without
    `driver_ip` it goes to whoever sent `command`, once `streaming` is set.
    Reads get `reads[text]` (the battery level by default); moves are answered
    only with `answer_moves` (otherwise they stay in flight); `rc` never is.
    `numbered` frames carry their counter in `time` (motors-on seconds, which a
    driver reads as flying), so that a benchmark can tell them apart.
    """

    def __init__(
        self,
        ip: str,
        driver_ip: str | None = None,
        port: int = 8889,
        state_port: int = 8890,
        bat: int = 55,
        h: int = 0,
        state_hz: float = 10.0,
        answer_moves: bool = False,
        reads: Mapping[str, str] | None = None,
        numbered: bool = False,
    ):
        self.ip = ip
        self.state_port = state_port
        self.state_hz = state_hz
        self.bat = bat
        self.h = h
        self.answer_moves = answer_moves
        self.reads = dict(reads or {})
        self.numbered = numbered
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.bind((ip, port))
        self.sock.settimeout(0.05)
        self.arrivals: list[tuple[int, bytes]] = []  # (perf_counter_ns, datagram)
        self.state_sent: dict[int, float] = {}  # counter -> time.time() just after the send
        self._kernel: list[tuple[float, str]] = []  # (kernel receive time, Unix s; text)
        self._target: str | None = driver_ip
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.streaming = threading.Event()
        if driver_ip is not None:
            self.streaming.set()
        self._threads = [
            threading.Thread(target=self._serve, daemon=True),
            threading.Thread(target=self._stream, daemon=True),
        ]
        for t in self._threads:
            t.start()

    def __enter__(self) -> FakeDrone:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, ancdata, _, source = self.sock.recvmsg(2048, socket.CMSG_SPACE(TIMESPEC.size))
            except (TimeoutError, OSError):
                continue
            now = time.perf_counter_ns()
            stamp = next(
                (
                    TIMESPEC.unpack(d[: TIMESPEC.size])
                    for level, kind, d in ancdata
                    if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS
                ),
                None,
            )
            assert stamp is not None, "no kernel timestamp on a datagram"
            text = data.decode(errors="replace")
            with self._lock:
                self.arrivals.append((now, data))
                self._kernel.append((stamp[0] + stamp[1] / 1e9, text))
            reply = self._reply(text, source)
            if reply is not None:
                try:
                    self.sock.sendto(reply.encode(), source)
                except OSError:
                    return

    def _reply(self, text: str, source: tuple[str, int]) -> str | None:
        text = text.strip()
        word = text.split()[0] if text.split() else ""
        if word == "command" and self._target is None:
            self._target = source[0]
        if word.endswith("?"):
            return self.reads.get(text, str(self.bat))
        if word in ALWAYS_ANSWERED or (self.answer_moves and word != "rc"):
            return "ok"
        return None

    def _stream(self) -> None:
        counter = 0
        period = 1.0 / self.state_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            if self._target is None or not self.streaming.is_set():
                continue
            counter += 1
            try:
                frame = state_text(self.bat, self.h, counter if self.numbered else 0)
                self.sock.sendto(frame, (self._target, self.state_port))
            except OSError:
                return
            self.state_sent[counter] = time.time()

    @property
    def driver(self) -> tuple[str, int]:
        """Where the state goes: the driver's state address (known once `command` came, without driver_ip)."""
        assert self._target is not None, "no driver address yet"
        return (self._target, self.state_port)

    def wait_for_command(self, timeout: float = 30.0) -> None:
        wait_until(lambda: self._target is not None, timeout, what="`command` from the driver")

    def texts(self) -> list[str]:
        with self._lock:
            return [t for _, t in self._kernel]

    def times(self) -> list[float]:
        """Kernel arrival stamps (Unix s) of every datagram, in order."""
        with self._lock:
            return [t for t, _ in self._kernel]

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(1.0)
        self.sock.close()


def fake_drone(local_base: str, sim_base: str, h: int = 0) -> FakeDrone:
    """Drone 1 of `sim_base`, streaming to the driver's local address of drone 1."""
    return FakeDrone(drone_address(sim_base, 1), drone_address(local_base, 1), h=h)
