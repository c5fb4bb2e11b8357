"""The Zenoh edge of the fleet mission: subscriptions, publications, queryable and tokens."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

from common import codec, keys
from common.models import Event, Pose
from common.service import BackgroundSession
from common.session import CONTROLLER_LEASE_MS, guarded, put_bytes, put_msg, reply_msg
from services.mission.config import MissionConfig
from services.mission.control import ControlError, parse_control
from services.mission.fleet import Effects, FleetMission

log = logging.getLogger(__name__)

SERVICE = "mission"
IDLE_TICK_S = 0.25  # no mission running: nothing to time but the status re-publication


class MissionNode:
    """The served drones' poses and events into one FleetMission; its effects out through `apply`.

    A controller token per drone is held exactly while the mission flies it, as rrn holds one.

    The session has the controllers' short lease: a frozen mission service loses its tokens soon,
    and each driver's deadman hovers and lands its drone.
    """

    def __init__(self, ids: list[str], cfg: MissionConfig, zenoh_arg: str | None):
        self.cfg = cfg
        self.mission = FleetMission(ids, cfg)
        self._session: zenoh.Session | None = None
        self._send_lock = threading.RLock()  # a put may deliver to our own subscribers on this thread
        self._handles: list[zenoh.Subscriber[None] | zenoh.Queryable[None]] = []
        self._presence: list[zenoh.LivelinessToken] = []
        self._controllers: dict[str, zenoh.LivelinessToken] = {}
        self._bg = BackgroundSession(
            zenoh_arg, SERVICE, on_open=self._declare, on_close=self._undeclare, lease_ms=CONTROLLER_LEASE_MS
        )

    def run(self, stop: threading.Event) -> None:
        """Serve until `stop` is set; the clock ticks every `tick_s` while a mission runs, slower when idle
        (a `run` sends its takeoffs from the control callback, not from a tick)."""
        self._bg.start()
        log.info("mission serving %s", ", ".join(self.mission.ids))
        try:
            next_status = time.monotonic() + self.cfg.status_period_s
            while not stop.wait(self.cfg.tick_s if self.mission.running else IDLE_TICK_S):
                if self._session is None:
                    continue
                self._step(self.mission.tick)
                if time.monotonic() >= next_status:
                    next_status = time.monotonic() + self.cfg.status_period_s
                    self._publish_status()
        finally:
            self._bg.close()
            log.info("mission stopped")

    # ---- callbacks: one line each into the core ---------------------------------

    def _on_pose(self, sample: zenoh.Sample) -> None:
        self.mission.on_pose(codec.decode(sample.payload.to_bytes(), Pose))

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = codec.decode(sample.payload.to_bytes(), Event)
        except codec.DecodeError:
            return
        drone = keys.drone_id_of(str(sample.key_expr))
        self._step(lambda: self.mission.on_event(drone, event))

    def _on_control(self, sample: zenoh.Sample) -> None:
        try:
            control = parse_control(sample.payload.to_bytes())
        except ControlError as exc:
            log.warning("mission/control: %s", exc)
            reason = f"mission/control: {exc}"
            self._step(lambda: self.mission.on_bad_control(reason))
            return
        self._step(lambda: self.mission.on_control(control))

    def _on_status_query(self, query: zenoh.Query) -> None:
        reply_msg(query, keys.mission_status(), self.mission.status())

    # ---- the one way out ---------------------------------------------------------

    def _step(self, decide: Callable[[], Effects]) -> None:
        """The core decides and its effects leave under one lock: a `stop` decided after a step's
        commands can never overtake them on the way out."""
        with self._send_lock:
            self.apply(decide())

    def apply(self, out: Effects) -> None:
        session = self._session
        if session is None:
            return
        with self._send_lock:
            flying = set(self.mission.flying_ids)
            for drone in flying - set(self._controllers):  # before its first command
                self._controllers[drone] = session.liveliness().declare_token(
                    keys.alive_control(drone, SERVICE)
                )
            for drone, command in out.commands:
                log.info("drone %s: mission sends %s (token %s)", drone, command.sdk_text(), command.token)
                put_bytes(session, keys.cmd(drone), codec.command_payload(command))
            for drone in set(self._controllers) - flying:  # after its last command (the stop)
                self._controllers.pop(drone).undeclare()
            if out.status_changed:
                self._publish_status()

    def _publish_status(self) -> None:
        if self._session is not None:
            put_msg(self._session, keys.mission_status(), self.mission.status())

    # ---- the session's life ------------------------------------------------------

    def _declare(self, session: zenoh.Session) -> None:
        for i in self.mission.ids:
            self._handles += [
                session.declare_subscriber(keys.twin_pose(i), guarded(f"{i} pose", self._on_pose)),
                session.declare_subscriber(keys.events(i), guarded(f"{i} events", self._on_event)),
            ]
            self._presence.append(session.liveliness().declare_token(keys.alive(i, SERVICE)))
        self._handles += [
            session.declare_subscriber(keys.mission_control(), guarded("control", self._on_control)),
            session.declare_queryable(keys.mission_status(), guarded("status query", self._on_status_query)),
        ]
        self._session = session
        self._publish_status()

    def _undeclare(self, session: zenoh.Session) -> None:
        with self._send_lock:
            self._session = None
            for token in self._controllers.values():
                token.undeclare()
            self._controllers.clear()
        for h in self._handles:
            h.undeclare()
        for token in self._presence:
            token.undeclare()
        self._handles, self._presence = [], []
