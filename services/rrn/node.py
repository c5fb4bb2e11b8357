"""The Zenoh edge of rrn: subscriptions, publications, queryables and tokens for every served drone."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

from common import codec, keys
from common.models import Event, RrnRoute
from common.service import BackgroundSession
from common.session import CONTROLLER_LEASE_MS, guarded, put_bytes, put_msg, reply_msg
from services.rrn.config import RrnConfig
from services.rrn.drone import DroneRrn, Effects
from services.rrn.fleet import FleetRrn

log = logging.getLogger(__name__)


class DroneNode:
    """One drone's keys, wired to its DroneRrn."""

    def __init__(
        self,
        session: zenoh.Session,
        rrn: DroneRrn,
        on_control: Callable[[str, bytes], None],
        on_repeating: Callable[[], None],
    ):
        self.session = session
        self.rrn = rrn
        self._fleet_control = on_control
        self._on_repeating = on_repeating
        i = rrn.id
        self._route_key = keys.rrn_route(i)
        self._route_shown: tuple[object, ...] | None = None
        self._cmd_key = keys.cmd(i)
        self._events_key = keys.events(i)
        self._status_key = keys.rrn_status(i)
        self._send_lock = threading.RLock()  # a put may deliver to our own subscribers on this thread
        self._controller: zenoh.LivelinessToken | None = None
        self._handles: list[zenoh.Subscriber[None] | zenoh.Queryable[None]] = [
            session.declare_subscriber(keys.twin_pose(i), guarded(f"{i} pose", self._on_pose)),
            session.declare_subscriber(self._events_key, guarded(f"{i} events", self._on_event)),
            session.declare_subscriber(self._cmd_key, guarded(f"{i} cmd", self._on_cmd)),
            session.declare_subscriber(keys.rrn_control(i), guarded(f"{i} control", self._on_control)),
            session.declare_queryable(self._status_key, guarded(f"{i} status query", self._on_status_query)),
            session.declare_queryable(
                keys.rrn_routes(i), guarded(f"{i} routes query", self._on_routes_query)
            ),
        ]
        self._presence = session.liveliness().declare_token(keys.alive(i, "rrn"))
        self.publish_status()

    def _on_pose(self, sample: zenoh.Sample) -> None:
        self.rrn.on_pose_payload(sample.payload.to_bytes())

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = codec.decode(sample.payload.to_bytes(), Event)
        except codec.DecodeError:
            return
        if event.type != "rrn":
            self.apply(self.rrn.on_event(event))

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        self.apply(self.rrn.on_cmd(codec.decode_command(sample.payload.to_bytes())))

    def _on_control(self, sample: zenoh.Sample) -> None:
        self._fleet_control(self.rrn.id, sample.payload.to_bytes())

    def _on_status_query(self, query: zenoh.Query) -> None:
        reply_msg(query, self._status_key, self.rrn.status())

    def _on_routes_query(self, query: zenoh.Query) -> None:
        reply_msg(query, keys.rrn_routes(self.rrn.id), self.rrn.routes())

    def tick(self) -> None:
        self.apply(self.rrn.tick())

    def apply(self, out: Effects) -> None:
        # One sender at a time, so that commands leave in the order the repeater decided them.
        with self._send_lock:
            for command in out.commands:
                log.info("drone %s: rrn sends %s (token %s)", self.rrn.id, command.sdk_text(), command.token)
                put_bytes(self.session, self._cmd_key, codec.command_payload(command))
            for event in out.events:
                put_msg(self.session, self._events_key, event)
            self._follow_controller()
            if out.status_changed:
                self.publish_status(route_always=False)

    def publish_status(self, route_always: bool = True) -> None:
        """The status; the route too when it changed (its points or target), or always if asked."""
        put_msg(self.session, self._status_key, self.rrn.status())
        route = self.rrn.route_view()
        shown = _route_signature(route)
        if route_always or shown != self._route_shown:
            self._route_shown = shown
            put_msg(self.session, self._route_key, route)

    def _follow_controller(self) -> None:
        """Hold the controller token exactly while repeating, so the driver's deadman covers a dead rrn."""
        if self.rrn.repeating and self._controller is None:
            self._controller = self.session.liveliness().declare_token(keys.alive_control(self.rrn.id, "rrn"))
            self._on_repeating()
        elif not self.rrn.repeating and self._controller is not None:
            self._controller.undeclare()
            self._controller = None

    def close(self) -> None:
        with self._send_lock:
            if self._controller is not None:
                self._controller.undeclare()
                self._controller = None
        for h in self._handles:
            h.undeclare()
        self._presence.undeclare()


def _route_signature(route: RrnRoute) -> tuple[object, ...]:
    return (route.state, route.route, len(route.points), route.target)


class RrnNode:
    """Every served drone's DroneRrn, wired to Zenoh once the background session opens.

    The session has the controllers' short lease: a frozen rrn loses its controller token soon.
    """

    def __init__(self, ids: list[str], cfg: RrnConfig, zenoh_arg: str | None):
        self.cfg = cfg
        self.drones = [DroneRrn(i, cfg) for i in ids]
        self.fleet = FleetRrn(self.drones)
        self._nodes: list[DroneNode] = []
        self._wake = threading.Event()  # set by a repeat that starts, and at stop
        self._bg = BackgroundSession(
            zenoh_arg, "rrn", on_open=self._declare, on_close=self._undeclare, lease_ms=CONTROLLER_LEASE_MS
        )

    def run(self, stop: threading.Event) -> None:
        """Serve every id until `stop` is set, re-publishing the status every `status_period_s`.

        The repeats' clock ticks every `tick_s` only while a drone repeats: nothing else needs a
        tick, so an idle rrn wakes once a status period. A repeat that starts wakes the loop.
        """
        self._bg.start()
        threading.Thread(target=self._wake_at, args=(stop,), name="rrn-stop", daemon=True).start()
        log.info("rrn serving %s, routes in %s", ", ".join(d.id for d in self.drones), self.cfg.routes_dir)
        try:
            period = self.cfg.status_period_s
            next_status = time.monotonic() + period
            while True:
                wait = next_status - time.monotonic()
                if any(node.rrn.repeating for node in self._nodes):
                    wait = min(wait, self.cfg.tick_s)
                self._wake.wait(max(0.0, wait))
                if stop.is_set():
                    break
                self._wake.clear()  # before the repeats are looked at, so that one started now is seen
                for node in self._nodes:
                    if node.rrn.repeating:
                        node.tick()
                now = time.monotonic()
                if now >= next_status:
                    next_status = max(next_status + period, now)
                    for node in self._nodes:
                        node.publish_status()
        finally:
            self.close()

    def _wake_at(self, stop: threading.Event) -> None:
        """The loop waits on _wake (a repeat starting sets it), so a stop must set it too."""
        stop.wait()
        self._wake.set()

    def close(self) -> None:
        self._bg.close()
        for rrn in self.drones:
            rrn.close()
        log.info("rrn stopped")

    def _declare(self, session: zenoh.Session) -> None:
        self._nodes = [DroneNode(session, rrn, self._on_control, self._wake.set) for rrn in self.drones]

    def _on_control(self, drone_id: str, payload: bytes) -> None:
        """One control message may start repeats on several drones; each drone's node sends its own."""
        nodes = {node.rrn.id: node for node in self._nodes}
        for target, effects in self.fleet.on_control(drone_id, payload).items():
            nodes[target].apply(effects)

    def _undeclare(self, session: zenoh.Session) -> None:
        nodes, self._nodes = self._nodes, []
        for node in nodes:
            node.close()
