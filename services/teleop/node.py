"""The Zenoh edge of teleop: commands out, state/pose/events/status in, presence and controller tokens.

The session opens in the background (common.service.BackgroundSession), retried
until a router answers: the cockpit stays usable meanwhile ("no link").
"""

from __future__ import annotations

import logging
import secrets
import threading
import time
from collections.abc import Callable
from typing import TypeVar

import zenoh
from pydantic import BaseModel

from common import codec, keys
from common.codec import TEXT
from common.models import Command, DriverStatus, Event, Pose, RrnStatus, StateFrame
from common.service import BackgroundSession
from common.session import CONTROLLER_LEASE_MS, guarded, put_bytes
from services.teleop.cmdlog import CommandLog
from services.teleop.config import TeleopConfig
from services.teleop.model import Fleet

log = logging.getLogger(__name__)

SERVICE = "teleop"
QUERY_TIMEOUT_S = 1.0
TEXT_ENCODING = zenoh.Encoding(TEXT)

M = TypeVar("M", bound=BaseModel)


class TeleopNode:
    """Owns the session; `send` and `rrn_control` are safe from any thread, and never block on the network."""

    def __init__(
        self, ids: list[str], cfg: TeleopConfig, zenoh_arg: str | None, fleet: Fleet, cmdlog: CommandLog
    ):
        self.ids = ids
        self.fleet = fleet
        self.cmdlog = cmdlog
        self.poll_s = cfg.status_poll_s
        self._prefix = f"tp{secrets.token_hex(3)}"
        self._count = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._keep: list[zenoh.Subscriber[None] | zenoh.LivelinessToken] = []
        self._poller: threading.Thread | None = None
        # The controllers' short lease: a frozen cockpit loses its controller tokens soon.
        self._bg = BackgroundSession(
            zenoh_arg, SERVICE, on_open=self._declare, on_close=self._undeclare, lease_ms=CONTROLLER_LEASE_MS
        )

    @property
    def connected(self) -> bool:
        return self._bg.session is not None

    def start(self) -> None:
        self._bg.start()

    def send(self, drone_id: str, command: Command) -> str | None:
        """Put `command` on tello/<id>/cmd with a fresh token, log it; None when there is no session yet."""
        session = self._bg.session
        if session is None:
            return None
        with self._lock:
            self._count += 1
            token = f"{self._prefix}-{self._count}"
        stamped = command.model_copy(update={"token": token, "source": command.source or SERVICE})
        text = stamped.sdk_text()
        self.fleet.on_sent(drone_id, token, text)
        try:
            put_bytes(session, keys.cmd(drone_id), codec.command_payload(stamped))
        except zenoh.ZError as exc:
            log.warning("drone %s: put %s failed: %s", drone_id, text, exc)
            return None
        self.cmdlog.write(drone_id, "cmd", text, token)
        if not text.startswith("rc "):
            log.info("drone %s: sent %s (token %s)", drone_id, text, token)
        return token

    def rrn_control(self, drone_id: str, text: str) -> bool:
        """Put RRN control text (`record`, `stop`, `repeat last`, `abort`) on tello/<id>/rrn/control."""
        session = self._bg.session
        if session is None:
            return False
        try:
            put_bytes(session, keys.rrn_control(drone_id), text.encode(), TEXT_ENCODING)
        except zenoh.ZError as exc:
            log.warning("drone %s: rrn %s failed: %s", drone_id, text, exc)
            return False
        self.cmdlog.write(drone_id, "rrn", text, None)
        log.info("drone %s: rrn control %s", drone_id, text)
        return True

    def close(self) -> None:
        self._stop.set()
        if self._poller is not None:
            self._poller.join(timeout=QUERY_TIMEOUT_S + 1.0)
        self._bg.close()
        log.info("teleop node closed (ids %s)", ", ".join(self.ids))

    # ---- internals -------------------------------------------------------

    def _declare(self, session: zenoh.Session) -> None:
        live = session.liveliness()
        for i in self.ids:
            self._keep.append(live.declare_token(keys.alive(i, SERVICE)))
            self._keep.append(live.declare_token(keys.alive_control(i, SERVICE)))
            self._listen(session, keys.twin_pose(i), Pose, self.fleet.on_pose)
            self._listen(session, keys.state(i), StateFrame, self.fleet.on_state)
            self._listen(session, keys.events(i), Event, self.fleet.on_event)
            self._listen(session, keys.rrn_status(i), RrnStatus, self.fleet.on_rrn)
            self._listen(session, keys.driver_status(i), DriverStatus, self.fleet.on_status)
            self._keep.append(
                live.declare_subscriber(
                    keys.alive(i, "driver"), guarded("driver-alive", self._on_driver_alive), history=True
                )
            )
        self.fleet.set_router("up" if session.info.routers_zid() else "lost")
        log.info("teleop: session open, serving %s", ", ".join(self.ids))
        self._poller = threading.Thread(target=self._poll, args=(session,), name="teleop-poll", daemon=True)
        self._poller.start()

    def _undeclare(self, session: zenoh.Session) -> None:
        for item in reversed(self._keep):
            try:
                item.undeclare()
            except zenoh.ZError:
                pass
        self._keep.clear()

    def _listen(self, session: zenoh.Session, key: str, model: type[M], sink: Callable[[M], None]) -> None:
        self._keep.append(session.declare_subscriber(key, guarded(key, self._decoder(model, sink))))

    def _decoder(self, model: type[M], sink: Callable[[M], None]) -> Callable[[zenoh.Sample], None]:
        def on(sample: zenoh.Sample) -> None:
            try:
                sink(codec.decode(sample.payload.to_bytes(), model))
            except codec.DecodeError as exc:
                log.debug("undecodable %s on %s: %s", model.__name__, sample.key_expr, exc)

        return on

    def _on_driver_alive(self, sample: zenoh.Sample) -> None:
        drone_id = keys.drone_id_of(str(sample.key_expr))
        self.fleet.on_driver_alive(drone_id, sample.kind == zenoh.SampleKind.PUT)

    def _poll(self, session: zenoh.Session) -> None:
        """Ask the driver's status (a queryable) and watch the router link, about every `poll_s`."""
        while not self._stop.is_set():
            started = time.monotonic()
            self.fleet.set_router("up" if session.info.routers_zid() else "lost")
            for i in self.ids:
                self._query(session, keys.driver_status(i), DriverStatus, self.fleet.on_status)
                if self.fleet.snapshot(i).rrn is None:
                    self._query(session, keys.rrn_status(i), RrnStatus, self.fleet.on_rrn)
                if self._stop.is_set():
                    return
            self._stop.wait(max(0.05, self.poll_s - (time.monotonic() - started)))

    def _query(self, session: zenoh.Session, key: str, model: type[M], sink: Callable[[M], None]) -> None:
        try:
            for reply in session.get(key, timeout=QUERY_TIMEOUT_S):
                if reply.ok is None:
                    continue
                try:
                    sink(codec.decode(reply.ok.payload.to_bytes(), model))
                except codec.DecodeError as exc:
                    log.debug("undecodable reply on %s: %s", key, exc)
        except zenoh.ZError as exc:
            log.debug("query %s failed: %s", key, exc)
