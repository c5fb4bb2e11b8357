"""Sim test helpers: a world driven tick by tick with a fake clock, and an in-process UDP sim."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Sequence

from common import addressing
from common.models import SimFaults, SimTruth
from common.worldmap import WorldMap
from services.sim.config import SimConfig
from services.sim.drone import SimReply
from services.sim.udp import UdpServer
from services.sim.world import World

CLIENT = ("127.0.0.1", 40000)
DT = 0.02


class Clocked:
    def __init__(self, ids: list[str] | None = None, worldmap: WorldMap | None = None, **config: object):
        self.now = 1000.0
        cfg = SimConfig(**{"noise": False, **config})  # type: ignore[arg-type]
        self.world = World(ids or ["1"], cfg.world_params(), self.now, worldmap)
        self.replies: list[tuple[str, str]] = []  # (drone id, text)

    def send(self, text: str, index: int = 0) -> list[str]:
        out = self.world.handle(index, text, CLIENT, self.now)
        self._keep(self.world.drones[index].id, out)
        return [r.text for r in out]

    def _keep(self, drone_id: str, replies: list[SimReply]) -> None:
        self.replies += [(drone_id, r.text) for r in replies]

    def run(self, seconds: float) -> list[str]:
        """Step the world for `seconds`; return the replies of drone 0 that came meanwhile."""
        before = len(self.replies)
        for _ in range(int(round(seconds / DT))):
            self.now += DT
            for drone, reply in self.world.step(self.now):
                self._keep(drone.id, [reply])
        first = self.world.drones[0].id
        return [text for i, text in self.replies[before:] if i == first]

    def until_reply(self, text: str, limit: float = 30.0, index: int = 0) -> float:
        """Send `text`, run until drone `index` answers; return the elapsed simulated time."""
        drone_id = self.world.drones[index].id
        start = self.now
        got = self.send(text, index)
        assert got == [], f"{text}: immediate reply {got}"
        before = len(self.replies)
        while self.now - start < limit:
            self.run(DT)
            answers = [t for i, t in self.replies[before:] if i == drone_id]
            if answers:
                assert answers == ["ok"], f"{text}: {answers}"
                return self.now - start
        raise AssertionError(f"{text}: no reply within {limit} s")

    def truth(self, index: int = 0):
        return self.world.truths(self.now)[index]

    def airborne(self, index: int = 0) -> Clocked:
        assert self.send("command", index) == ["ok"]
        self.until_reply("takeoff", index=index)
        return self


class RecordingEdge:
    """An in-process stand-in for SimNode: keeps every truth, feeds faults from the test."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.truths: list[SimTruth] = []
        self._faults: list[tuple[int, SimFaults]] = []

    def ready(self) -> bool:
        return True

    def publish_truths(self, indices: Sequence[int], truths: list[SimTruth]) -> None:
        with self._lock:
            self.truths.extend(truths)

    def pending_faults(self) -> list[tuple[int, SimFaults]]:
        with self._lock:
            out, self._faults = self._faults, []
        return out

    def inject(self, index: int, faults: SimFaults) -> None:
        with self._lock:
            self._faults.append((index, faults))

    def snapshot(self) -> list[SimTruth]:
        with self._lock:
            return list(self.truths)

    def last(self, drone_id: str) -> SimTruth:
        with self._lock:
            for truth in reversed(self.truths):
                if truth.id == drone_id:
                    return truth
        raise AssertionError(f"no truth of drone {drone_id} yet")


class RunningSim:
    """A UdpServer on real loopback sockets, its loop in a thread; stopped by close()."""

    def __init__(self, ids: list[str], base: str, port: int, state_port: int, **config: object):
        cfg = SimConfig(**{"noise": False, "ip": base, "port": port, "state_port": state_port, **config})  # type: ignore[arg-type]
        numbers = addressing.drone_numbers(ids)
        self.addresses = [(addressing.drone_address(base, numbers[i]), port) for i in ids]
        self.edge = RecordingEdge()
        self.world = World(ids, cfg.world_params(), time.monotonic())
        self.server = UdpServer(self.world, self.addresses, cfg.physics_hz, cfg.state_hz, edge=self.edge)
        self.server.open()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.server.run, args=(self._stop,), daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.server.close()


class UdpClient:
    """A plain UDP socket talking to one simulated drone."""

    def __init__(self, drone: tuple[str, int], timeout: float = 5.0):
        self.drone = drone
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(timeout)

    def __enter__(self) -> UdpClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, data: bytes | str) -> None:
        self.sock.sendto(data.encode() if isinstance(data, str) else data, self.drone)

    def ask(self, data: bytes | str, timeout: float | None = None) -> str | None:
        """Send and wait for one reply from the drone's address; None on timeout."""
        self.send(data)
        return self.receive(timeout)

    def receive(self, timeout: float | None = None) -> str | None:
        if timeout is not None:
            self.sock.settimeout(timeout)
        try:
            while True:
                data, addr = self.sock.recvfrom(4096)
                if addr == self.drone:
                    return data.decode()
        except TimeoutError:
            return None

    def close(self) -> None:
        self.sock.close()
