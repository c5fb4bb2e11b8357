"""End-to-end set-up for driver tests: router, sim, driver on private loopback addresses, and probes."""

from __future__ import annotations

import json
import socket
import struct
import threading
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from common import keys
from common.addressing import drone_address
from common.models import DriverStatus, Event, SimFaults, SimTruth
from tests.support import BLOCK, Collector, Proc, Processes, get_one, private_loopback_base, wait_until


@dataclass
class Stack:
    """Handles on one running driver (and usually a sim) for drones `ids`."""

    procs: Processes
    router: str
    session: zenoh.Session
    ids: list[str]
    sim_base: str
    local_base: str
    driver: Proc | None = None
    drone_ips: list[str] | None = None  # station mode: one address per drone instead of the sim_base scheme
    events: dict[str, Collector[Event]] = field(default_factory=dict)
    truth: dict[str, Collector[SimTruth]] = field(default_factory=dict)

    def start_sim(self) -> Proc:
        where = ["--drone-ip", *self.drone_ips] if self.drone_ips else ["--ip", self.sim_base]
        proc = self.procs.service(
            "services.sim", "--id", *self.ids, *where, "--zenoh", self.router, "--no-noise"
        )
        for i in self.ids:
            self.truth[i] = Collector(self.session, keys.sim_truth(i), SimTruth)
            wait_until(lambda i=i: self.truth[i].last(), 15.0, what=f"sim truth of drone {i}")
        return proc

    def start_driver(
        self, *flags: str, config: dict[str, object] | None = None, tmp: Path | None = None
    ) -> Proc:
        self.driver = self.new_driver(self.ids, *flags, config=config, tmp=tmp)
        return self.driver

    def new_driver(
        self, ids: list[str], *flags: str, config: dict[str, object] | None = None, tmp: Path | None = None
    ) -> Proc:
        """A driver for `ids`, started and waited for until its link to every drone is up."""
        args = [
            "--id",
            *ids,
            "--drone-ip",
            *(self.drone_ips or [self.sim_base]),
            "--local-ip",
            self.local_base,
            "--zenoh",
            self.router,
            "--log-level",
            "DEBUG",
            *flags,
        ]
        if config:
            assert tmp is not None
            path = tmp / "driver.json"
            path.write_text(json.dumps({"driver": config}))
            args += ["--config", str(path)]
        for i in ids:
            self.events.setdefault(i, Collector(self.session, keys.events(i), Event))
        proc = self.procs.service("services.driver", *args)
        for i in ids:
            wait_until(
                lambda i=i: (s := self.status(i)) is not None and s.link == "up",
                15.0,
                what=f"driver link up for drone {i}",
            )
        return proc

    def put(self, text: str, drone: str = "1") -> None:
        self.session.put(keys.cmd(drone), text.encode(), congestion_control=BLOCK)

    def fault(self, faults: SimFaults, drone: str = "1") -> None:
        self.session.put(
            keys.sim_faults(drone),
            faults.model_dump_json(exclude_none=True).encode(),
            congestion_control=BLOCK,
        )

    def status(self, drone: str = "1") -> DriverStatus | None:
        got = get_one(self.session, keys.driver_status(drone), DriverStatus, timeout=2.0)
        return got[0] if got else None

    def wait_event(self, drone: str, timeout: float, what: str, **match: object) -> Event:
        def ok(e: Event) -> bool:
            return all(getattr(e, k) == v for k, v in match.items())

        return self.events[drone].wait_for(ok, timeout, what=what)

    def has_event(self, drone: str, **match: object) -> bool:
        return any(all(getattr(e, k) == v for k, v in match.items()) for e in self.events[drone].snapshot())

    def flying(self, drone: str = "1") -> bool:
        last = self.truth[drone].last()
        return bool(last and last.flying)

    def take_off(self, drone: str = "1") -> None:
        self.put("takeoff", drone)
        wait_until(
            lambda: (t := self.truth[drone].last()) and t.flying and t.z > 0.7,
            10.0,
            what=f"drone {drone} in the air",
        )
        wait_until(
            lambda: self.has_event(drone, type="answered", cmd="takeoff"), 5.0, what="takeoff answered"
        )

    def wait_landed(self, drone: str = "1", timeout: float = 10.0) -> None:
        wait_until(
            lambda: (t := self.truth[drone].last()) and not t.flying, timeout, what=f"drone {drone} landed"
        )


def new_stack(procs: Processes, router: str, session: zenoh.Session, ids: list[str] | None = None) -> Stack:
    return Stack(procs, router, session, ids or ["1"], private_loopback_base(), private_loopback_base())


SO_TIMESTAMPNS = 35  # Linux <asm-generic/socket.h>; the socket module does not export it
TIMESPEC = struct.Struct("qq")


class FakeDrone:
    """A UDP socket standing in for drone 1: answers reads and simple commands, streams the state of a
    drone at height `h` (landed by default), and records every datagram with the kernel's arrival stamp.

    Pacing is a property of the wire: the test process's own scheduling must not
    make two datagrams look closer than they arrived, so SO_TIMESTAMPNS has the
    kernel stamp each datagram when it lands in the socket. Moves are never
    answered: they stay in flight.
    """

    def __init__(
        self, ip: str, driver_ip: str, port: int = 8889, state_port: int = 8890, bat: int = 55, h: int = 0
    ):
        self.driver = (driver_ip, state_port)
        self.bat = bat
        self.h = h
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.bind((ip, port))
        self.sock.settimeout(0.05)
        self._arrivals: list[tuple[float, str]] = []  # (kernel receive time, Unix s; text)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._serve, daemon=True),
            threading.Thread(target=self._stream, daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, ancdata, _, source = self.sock.recvmsg(2048, socket.CMSG_SPACE(TIMESPEC.size))
            except (TimeoutError, OSError):
                continue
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
                self._arrivals.append((stamp[0] + stamp[1] / 1e9, text))
            word = text.split()[0] if text.split() else ""
            if word.endswith("?"):
                self.sock.sendto(str(self.bat).encode(), source)
            elif word in ("command", "speed", "land", "stop", "emergency"):
                self.sock.sendto(b"ok", source)

    def _stream(self) -> None:
        while not self._stop.wait(0.1):
            try:
                self.sock.sendto(state_text(self.bat, self.h), self.driver)
            except OSError:
                return

    def texts(self) -> list[str]:
        with self._lock:
            return [t for _, t in self._arrivals]

    def times(self) -> list[float]:
        with self._lock:
            return [t for t, _ in self._arrivals]

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(1.0)
        self.sock.close()


def state_text(bat: int, h: int = 0) -> bytes:
    return (
        f"pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:60;temph:62;tof:{h + 10};h:{h};bat:{bat};"
        "baro:100.00;time:0;agx:0.00;agy:0.00;agz:-1000.00;\r\n"
    ).encode()


def fake_drone(local_base: str, sim_base: str, h: int = 0) -> FakeDrone:
    return FakeDrone(drone_address(sim_base, 1), drone_address(local_base, 1), h=h)
