"""The sim's node: the UDP loop, and its Zenoh edge (truth out, faults in, presence tokens).

The session opens in the background (common.service.BackgroundSession), so the
UDP side never waits for Zenoh: without a router the drones fly and answer as
usual; truth and faults start when it appears.
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence

import zenoh

from common import addressing, codec, keys
from common.config import ConfigError
from common.mapfile import load_optional_map
from common.models import SimFaults, SimTruth
from common.pads import PadLayout
from common.service import BackgroundSession
from common.session import msgpack_publisher
from services.sim.camera import CameraParams, Cameras
from services.sim.config import SimConfig
from services.sim.scene import room_of, scenery_of
from services.sim.udp import SimBindError, UdpServer
from services.sim.world import World

log = logging.getLogger(__name__)

TRUTH_DROP_WAIT_US = 0


def decode_faults(payload: bytes) -> SimFaults:
    """A fault injection from JSON, msgpack, or the bare word `clear`."""
    if payload.strip().lower() == b"clear":
        return SimFaults(clear=True)
    return codec.decode(payload, SimFaults)


def addresses(cfg: SimConfig, ids: list[str]) -> list[tuple[str, int]]:
    """Each drone's command address: drone n at ip+n-1, all at `ip` on their own interfaces, or the
    station-mode list `drone_ip`."""
    numbers = addressing.drone_numbers(ids)
    if cfg.interface is not None:
        if len(cfg.interface) != len(ids):
            raise ConfigError(
                f"--interface: {len(cfg.interface)} name(s) for {len(ids)} drone(s); give one per drone"
            )
        try:
            addressing.check_interfaces(cfg.interface)
        except ValueError as exc:
            raise ConfigError(f"--interface: {exc}") from None
        out = [(cfg.ip, cfg.port) for _ in ids]
    elif cfg.drone_ip is not None:
        if len(cfg.drone_ip) != len(ids):
            raise ConfigError(
                f"--drone-ip: {len(cfg.drone_ip)} address(es) for {len(ids)} drone(s); give one per drone"
            )
        twice = sorted({ip for ip in cfg.drone_ip if cfg.drone_ip.count(ip) > 1})
        if twice:
            raise ConfigError(f"--drone-ip: {', '.join(twice)} given twice: each drone has its own address")
        out = [(ip, cfg.port) for ip in cfg.drone_ip]
    else:
        try:
            out = [(addressing.drone_address(cfg.ip, numbers[i]), cfg.port) for i in ids]
        except ValueError as exc:
            raise ConfigError(f"--ip {cfg.ip}: {exc}") from None
    if not all(addressing.is_loopback(a) for a, _ in out):
        where = f"--drone-ip {' '.join(cfg.drone_ip)}" if cfg.drone_ip else f"--ip {cfg.ip}"
        raise ConfigError(f"{where}: the sim binds loopback addresses only (127.x.y.z)")
    return out


class SimNode:
    """The simulated fleet's UDP loop, with truth out and faults in once the background session opens."""

    def __init__(self, ids: list[str], cfg: SimConfig, zenoh_arg: str | None, pads: PadLayout | None = None):
        self.ids = ids
        self.cfg = cfg
        self.pads = pads
        self.worldmap = load_optional_map(cfg.map)
        if self.worldmap is not None:
            log.info(
                "sim: map %s: %d obstacle(s), walls %s",
                self.worldmap.name,
                len(self.worldmap.obstacles),
                self.worldmap.fence.walls,
            )
        self._addresses = addresses(cfg, ids)
        self._faults: queue.SimpleQueue[tuple[int, SimFaults]] = queue.SimpleQueue()
        self._publishers: list[zenoh.Publisher] = []
        self._declared: list[zenoh.Subscriber | zenoh.LivelinessToken] = []
        # A truth put into a full queue is dropped at once: Zenoh's default wait (1 ms per put) stalls
        # the UDP loop of a large fleet for longer than a state period, and then every drone's state.
        self._bg = BackgroundSession(
            zenoh_arg, "sim", on_open=self._declare, on_close=self._undeclare, drop_wait_us=TRUTH_DROP_WAIT_US
        )

    def _camera_params(self) -> CameraParams:
        params = self.cfg.camera_params()
        if self.worldmap is None:
            return params
        return dataclasses.replace(params, room=room_of(self.worldmap), scenery=scenery_of(self.worldmap))

    def run(self, stop: threading.Event) -> None:
        """Fly and answer on UDP until `stop` is set; Zenoh joins in whenever a router answers."""
        world = World(self.ids, self.cfg.world_params(self.pads), time.monotonic(), self.worldmap)
        server = UdpServer(
            world,
            self._addresses,
            self.cfg.physics_hz,
            self.cfg.state_hz,
            edge=self,
            cameras=Cameras(self.ids, self._camera_params()),
            interfaces=self.cfg.interface,
        )
        try:
            server.open()
        except SimBindError as exc:
            raise ConfigError(str(exc)) from None
        self._bg.start()
        try:
            server.run(stop)
        finally:
            server.close()
            self._bg.close()
            log.info("sim: stopped")

    # ---- Edge (called from the UDP loop) --------------------------------

    def ready(self) -> bool:
        return self._bg.session is not None

    def publish_truths(self, indices: Sequence[int], truths: list[SimTruth]) -> None:
        publishers = self._publishers
        for i, truth in zip(indices, truths):
            try:
                publishers[i].put(codec.to_msgpack(truth))
            except Exception as exc:  # a session closing under us; the next tick checks ready()
                log.debug("drone %s: truth not published: %s", truth.id, exc)
                return

    def pending_faults(self) -> list[tuple[int, SimFaults]]:
        out: list[tuple[int, SimFaults]] = []
        # The loop asks on every wake: an empty() test is cheaper than the Empty a get raises, and
        # the loop is the one reader, so what empty() denies a get finds.
        while not self._faults.empty():
            out.append(self._faults.get_nowait())
        return out

    # ---- the session's declarations -------------------------------------

    def _declare(self, session: zenoh.Session) -> None:
        self._declared = [session.liveliness().declare_token(keys.alive(i, "sim")) for i in self.ids]
        self._declared += [
            session.declare_subscriber(keys.sim_faults(drone_id), self._on_faults(index, drone_id))
            for index, drone_id in enumerate(self.ids)
        ]
        # DROP: a slow router must never stall the UDP loop that publishes.
        self._publishers = [msgpack_publisher(session, keys.sim_truth(i), block=False) for i in self.ids]
        log.info(
            "sim: Zenoh session open; truth on %s",
            keys.sim_truth(self.ids[0]) + (" ..." if len(self.ids) > 1 else ""),
        )

    def _undeclare(self, session: zenoh.Session) -> None:
        publishers, self._publishers = self._publishers, []
        for item in [*publishers, *self._declared]:
            item.undeclare()
        self._declared = []

    def _on_faults(self, index: int, drone_id: str) -> Callable[[zenoh.Sample], None]:
        def callback(sample: zenoh.Sample) -> None:
            try:
                faults = decode_faults(sample.payload.to_bytes())
            except codec.DecodeError as exc:
                log.warning("drone %s: invalid fault injection ignored: %s", drone_id, exc)
                return
            self._faults.put((index, faults))

        return callback
