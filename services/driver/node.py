"""The Zenoh edge of the driver: subscriptions, publications, the status queryable and the tokens.

Each callback is one line into the drones' safety cores, which
services/driver/loop.py keeps with their sockets and its I/O thread; what
they decide meets Zenoh in one place, `apply`. The session is a `BackgroundSession`
(common.service): opened on its own thread and retried with the shared
back-off until a router answers, while the drones' links (and their safety)
run from the first moment, router or not.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import zenoh

from common import codec, keys
from common.models import Event
from common.outbox import Outbox
from common.service import BackgroundSession
from common.session import MSGPACK_ENCODING, declare_keyexprs, msgpack_publisher, reply_msg
from services.driver.config import DriverConfig
from services.driver.guard import Guard
from services.driver.loop import Drone, Effects, IoLoop

log = logging.getLogger(__name__)

_QUIET = {"accepted", "sent", "answered"}
_LOUD = {"failed", "failsafe", "battery"}


@dataclass(frozen=True)
class Publishers:
    """One drone's declared publishers."""

    state: zenoh.Publisher
    events: zenoh.Publisher
    video: zenoh.Publisher


class DriverNode:
    """Every served drone's I/O and safety (IoLoop), wired to Zenoh once the background session opens."""

    def __init__(self, cfg: DriverConfig, ids: list[str], zenoh_arg: str | None, guard: Guard | None = None):
        self.loop = IoLoop(cfg, ids, self, guard)
        self.guard = guard
        self.outbox = Outbox("driver")
        self.zenoh = BackgroundSession(zenoh_arg, "driver", on_open=self._declare)
        self._pubs: dict[str, Publishers] = {}
        self._decls: list[object] = []

    def run(self, stop: threading.Event) -> None:
        self.zenoh.start()
        try:
            self.loop.run(stop)
        finally:
            self._pubs = {}
            self.outbox.close()  # drains what is queued into the still open session
            self.zenoh.close()
            self._decls.clear()
            self.loop.close()
            log.info("driver stopped")

    # ---- from Zenoh --------------------------------------------------------

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        self.loop.command(str(sample.key_expr), sample.payload.to_bytes())

    def _on_control(self, sample: zenoh.Sample) -> None:
        self.loop.controller(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def _on_pose(self, sample: zenoh.Sample) -> None:
        self.loop.pose(sample.payload.to_bytes())

    def _on_status_query(self, query: zenoh.Query) -> None:
        asked = zenoh.KeyExpr(str(query.key_expr))
        for drone in self.loop.drones.values():
            key = keys.driver_status(drone.id)
            if asked.intersects(zenoh.KeyExpr(key)):
                reply_msg(query, key, self.loop.status(drone))

    # ---- to Zenoh ----------------------------------------------------------

    def apply(self, drone: Drone, out: Effects) -> None:
        """The I/O thread's effects for one drone: events (logged too), a state frame, video frames."""
        pubs = self._pubs.get(drone.id)
        for event in out.events:
            self._log(drone.id, event)
            if pubs is not None:
                self.outbox.put(pubs.events, codec.to_msgpack(event), urgent=True)
        if out.state is not None and pubs is not None:
            self.outbox.put(pubs.state, out.state)
        for frame in out.video:
            # No outbox for video: a frame is worth most when new.
            if pubs is None:
                continue
            try:
                pubs.video.put(codec.to_msgpack_binary(frame))
            except zenoh.ZError as exc:
                log.debug("drone %s: video frame not published: %s", drone.id, exc)
                continue
            with self.loop.lock:  # the status thread reads the latencies
                drone.video.health.published(time.time() - frame.recv_time)

    def router_up(self) -> bool | None:
        session = self.zenoh.session
        if session is None:
            return None
        try:
            return bool(session.info.routers_zid())
        except zenoh.ZError:
            return None

    def _log(self, drone_id: str, event: Event) -> None:
        loud = event.type in _LOUD or event.state == "lost"
        level = logging.DEBUG if event.type in _QUIET else logging.WARNING if loud else logging.INFO
        if log.isEnabledFor(level):
            fields = event.model_dump(exclude_none=True, exclude={"type", "id", "t"})
            details = " ".join(f"{k}={v}" for k, v in fields.items())
            log.log(level, "drone %s: %s %s", drone_id, event.type, details)

    def _declare(self, session: zenoh.Session) -> None:
        heard = (keys.cmd, keys.twin_pose) if self.guard is not None else (keys.cmd,)
        self._decls += declare_keyexprs(session, (k(i) for i in self.loop.drones for k in heard))
        self._decls.append(session.declare_subscriber(keys.cmd(keys.ANY), self._on_cmd))
        if self.guard is not None:
            self._decls.append(session.declare_subscriber(keys.twin_pose(keys.ANY), self._on_pose))
        self._decls.append(
            session.liveliness().declare_subscriber(
                keys.alive_control_all(keys.ANY), self._on_control, history=True
            )
        )
        self._decls.append(session.declare_queryable(keys.driver_status(keys.ANY), self._on_status_query))
        pubs: dict[str, Publishers] = {}
        for drone_id in self.loop.drones:
            self._decls.append(session.liveliness().declare_token(keys.alive(drone_id, "driver")))
            pubs[drone_id] = Publishers(
                state=msgpack_publisher(session, keys.state(drone_id)),
                # BLOCK, as for state: an outcome event lost in a burst would leave a client guessing
                # (publishing runs on the outbox thread, so a slow router never stalls the I/O loop).
                events=msgpack_publisher(session, keys.events(drone_id)),
                # DROP and express: a congested router loses frames (subscribers see the seq gap and
                # wait for the next key frame) rather than stall the I/O thread or delay the stream.
                video=session.declare_publisher(
                    keys.video(drone_id),
                    encoding=MSGPACK_ENCODING,
                    congestion_control=zenoh.CongestionControl.DROP,
                    express=True,
                ),
            )
        self._pubs = pubs
