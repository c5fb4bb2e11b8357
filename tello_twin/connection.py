"""One Zenoh session per process and --zenoh value, and what it knows of each drone.

A `Connection` is shared by every Drone, AsyncDrone, Fleet and djitellopy
Tello of a process that names the same --zenoh value (`Connection.shared`),
and closed at exit. It opens with the controllers' short lease
(common.session.CONTROLLER_LEASE_MS), so that a frozen script loses its
controller tokens within it and the driver's deadman takes over.

Per drone, a `DroneLink` keeps one subscriber to the drone's events, feeds
them to an OutcomeTracker and resolves the waiter (tello_twin.waiters) of the
token each outcome ends. Of the several events a call causes (accepted, sent,
answered) it decodes only those that can end a waited call or open a
fail-safe window (OutcomeTracker.passes): the decoding runs on Zenoh's
thread, where it delays the event that wakes the caller. It watches the
driver's liveliness token, so that a call to a drone no driver serves fails
at once, and so that calls waiting when the driver goes fail instead of
waiting out their timeout. Commands leave through one declared publisher.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import os
import threading
import time
import uuid
from typing import TypeVar

import zenoh

from common import codec, keys
from common.liveliness import alive_keys, is_alive
from common.models import Command, Event, StateFrame
from common.outcome import OutcomeTracker
from common.session import CONTROLLER_LEASE_MS, DEFAULT_ENDPOINT, make_config, msgpack_publisher
from tello_twin.errors import NoDriver
from tello_twin.waiters import AsyncWaiter, ThreadWaiter, Waiter

log = logging.getLogger(__name__)

W = TypeVar("W", bound=Waiter)

ENV_ZENOH = "TELLO_TWIN_ZENOH"  # the default --zenoh value of scripts that do not pass one
CONNECT_TIMEOUT_S = 5.0
DRIVER_CHECK_S = 1.0  # how long a call waits for a driver's token to be seen
DRIVERS_LIST_S = 3.0  # how long Fleet() asks for drivers' tokens before it concludes there are none


class RouterUnreachable(ConnectionError):
    """No Zenoh router answered: start the stack (./deploy/run_all.sh) or check --zenoh."""


class DroneLink:
    """One drone as seen through one session: pending calls by token, the driver's presence, the latest state."""

    def __init__(self, session: zenoh.Session, drone_id: str, token_prefix: str):
        self.session = session
        self.id = drone_id
        self._prefix = token_prefix
        self._counter = itertools.count(1)
        self._lock = threading.Lock()
        self._pending: dict[str | int, tuple[Waiter, Command]] = {}
        self._tracker = OutcomeTracker()
        self._driver_up = False
        self._driver_changes = 0  # the driver tokens' comings and goings seen
        self._gone = f"the driver of drone {drone_id} went away"
        self._state: StateFrame | None = None
        self._state_sub: zenoh.Subscriber | None = None
        self._state_seen = threading.Condition(self._lock)
        self._driver_seen = threading.Condition(self._lock)
        # Declared once: a put through it skips the key's parsing and routing lookup of session.put.
        self._commands = msgpack_publisher(session, keys.cmd(drone_id))
        self._decls: list[zenoh.Subscriber[None]] = [
            session.declare_subscriber(keys.events(drone_id), self._on_event),
            session.liveliness().declare_subscriber(
                keys.alive(drone_id, "driver"), self._on_driver, history=True
            ),
        ]

    # ---- commands ----------------------------------------------------------

    def new_token(self) -> str:
        return f"{self._prefix}{next(self._counter)}"

    def submit(self, command: Command) -> ThreadWaiter:
        """Put `command` (which carries a fresh token) on tello/<id>/cmd; the waiter's `result(timeout)` is its outcome."""
        changes = self._driver_changes
        return self._submit(command, ThreadWaiter(), changes, self.driver_present())

    async def submit_async(self, command: Command) -> AsyncWaiter:
        """As submit, from a coroutine of the running loop: `await waiter.result(timeout)`. A driver not
        known to be up is looked for on a worker thread, so that the loop's other tasks run meanwhile."""
        changes = self._driver_changes
        present = self._driver_up or await asyncio.to_thread(self.driver_present)
        return self._submit(command, AsyncWaiter(asyncio.get_running_loop()), changes, present)

    def _submit(self, command: Command, waiter: W, changes: int, present: bool) -> W:
        """`changes`: the driver tokens' changes counted before `present` was looked up."""
        assert command.token is not None
        if not present:
            raise NoDriver(
                self.id,
                command.sdk_text(),
                f"no driver serves drone {self.id} (no {keys.alive(self.id, 'driver')})",
            )
        with self._lock:
            # A driver that went between the check and here failed the calls it found waiting, not
            # this one: without this, the call would wait out its timeout.
            if self._driver_changes != changes and not self._driver_up:
                raise NoDriver(self.id, command.sdk_text(), self._gone)
            self._pending[command.token] = (waiter, command)
        self.put(command)
        return waiter

    def put(self, command: Command) -> None:
        """Put without waiting: BLOCK congestion control, so that a burst is delayed, never dropped."""
        self._commands.put(codec.command_payload(command))

    def forget(self, token: str | int) -> None:
        with self._lock:
            self._pending.pop(token, None)

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            raw = codec.decode_obj(sample.payload.to_bytes())
        except codec.DecodeError:
            return
        if not isinstance(raw, dict):
            return
        token = raw.get("token")
        with self._lock:
            waited = isinstance(token, (str, int)) and token in self._pending
            if self._tracker.passes(raw.get("type"), raw.get("cmd"), waited):
                return
            try:
                event = codec.validated(raw, Event)
            except codec.DecodeError:
                return
            outcome = self._tracker.feed(event)
            waiting = self._pending.pop(outcome.token, None) if outcome is not None else None
        if outcome is not None and waiting is not None:
            waiting[0].resolve(outcome)

    # ---- the driver's presence ----------------------------------------------

    def _on_driver(self, sample: zenoh.Sample) -> None:
        up = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            self._driver_up = up
            self._driver_changes += 1
            self._driver_seen.notify_all()
            gone = [] if up else list(self._pending.values())
            if not up:
                self._pending.clear()
        for waiter, command in gone:
            waiter.fail(NoDriver(self.id, command.sdk_text(), self._gone))

    def driver_present(self) -> bool:
        """Whether the driver's token is alive; waits up to DRIVER_CHECK_S for the subscriber's history.

        A liveliness query right after the subscriber's declaration can come
        back empty (seen with zenoh 1.x), so the subscriber comes first and a
        query is asked only when it has not shown the driver in time.
        """
        if self._driver_up:
            return True  # every call asks: the lock and the condition only when it is not known up
        with self._lock:
            if self._driver_seen.wait_for(lambda: self._driver_up, DRIVER_CHECK_S):
                return True
        # a busy router can deliver the history late; a second look settles it
        return self.driver_confirmed()

    def driver_confirmed(self) -> bool:
        """What a liveliness query says of the driver, which then stands for what the subscriber holds.

        Asked when the subscriber's history has not shown the driver in time
        (so that the next call does not wait for it again), and when a call
        timed out: a history subscriber can miss an undeclaration
        (common/liveliness.py) and hold a driver that is gone, and every later
        call would wait out its timeout.
        """
        up = is_alive(self.session, keys.alive(self.id, "driver"), DRIVERS_LIST_S)
        with self._lock:
            self._driver_up = up
        return up

    # ---- state ---------------------------------------------------------------

    def latest_state(self, timeout: float) -> StateFrame | None:
        """The newest state frame (subscribing on first use; then waiting up to `timeout` for one)."""
        with self._lock:
            if self._state_sub is None:
                self._state_sub = self.session.declare_subscriber(keys.state(self.id), self._on_state)
            if self._state is None:
                self._state_seen.wait_for(lambda: self._state is not None, timeout)
            return self._state

    def _on_state(self, sample: zenoh.Sample) -> None:
        frame = codec.decode_or_none(sample.payload.to_bytes(), StateFrame)
        if frame is None:
            return
        with self._lock:
            self._state = frame
            self._state_seen.notify_all()

    def close(self) -> None:
        if self._state_sub is not None:
            self._state_sub.undeclare()
        for decl in self._decls:
            decl.undeclare()
        self._decls.clear()
        self._commands.undeclare()


class Connection:
    """A Zenoh session (client of a router, as the services) and a DroneLink per drone."""

    def __init__(self, zenoh_arg: str | None = None, connect_timeout: float = CONNECT_TIMEOUT_S):
        self.zenoh_arg = zenoh_arg if zenoh_arg is not None else os.environ.get(ENV_ZENOH)
        conf = make_config(self.zenoh_arg, lease_ms=CONTROLLER_LEASE_MS)
        conf.insert_json5("connect/timeout_ms", str(int(connect_timeout * 1000)))
        zenoh.try_init_log_from_env()
        try:
            self.session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise RouterUnreachable(
                f"cannot reach a Zenoh router ({self.zenoh_arg or DEFAULT_ENDPOINT}) within {connect_timeout:g} s: "
                f"is it running (./deploy/run_all.sh)? ({exc})"
            ) from None
        # Unique per process and connection: concurrent scripts never share a token.
        self._prefix = f"tt{os.getpid()}-{uuid.uuid4().hex[:8]}-"
        self._links: dict[str, DroneLink] = {}
        self._lock = threading.Lock()
        self._names = itertools.count(1)
        self.closed = False

    def link(self, drone_id: str) -> DroneLink:
        drone_id = keys.validate_id(drone_id)
        with self._lock:
            link = self._links.get(drone_id)
            if link is None:
                link = self._links[drone_id] = DroneLink(self.session, drone_id, self._prefix)
            return link

    def controller_name(self) -> str:
        return f"api-{os.getpid()}-{next(self._names)}"

    def declare_controller(self, drone_id: str, name: str) -> zenoh.LivelinessToken:
        """tello/<id>/alive/control/<name>: "someone is flying this drone" (the driver's deadman)."""
        return self.session.liveliness().declare_token(keys.alive_control(drone_id, name))

    def drivers_up(self, timeout: float = DRIVERS_LIST_S) -> list[str]:
        """The ids whose driver token is alive now.

        An empty answer is asked again until `timeout`: a fleet of no drones is
        the one answer a caller cannot act on, and a router just started may not
        hold the drivers' tokens yet. Each look takes common.liveliness.SETTLE_S
        at least (why: common/liveliness.py).
        """
        deadline = time.monotonic() + timeout
        while True:
            left = max(deadline - time.monotonic(), 0.1)
            ids = {
                keys.drone_id_of(k) for k in alive_keys(self.session, keys.alive(keys.ANY, "driver"), left)
            }
            if ids or time.monotonic() >= deadline:
                return sorted(ids, key=_id_order)
            time.sleep(0.1)

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            links, self._links = list(self._links.values()), {}
        for link in links:
            link.close()
        self.session.close()

    # ---- one shared connection per --zenoh value ------------------------------

    _shared: dict[str | None, Connection] = {}
    _shared_lock = threading.Lock()

    @classmethod
    def shared(cls, zenoh_arg: str | None = None) -> Connection:
        """The process's connection for this --zenoh value (None: $TELLO_TWIN_ZENOH or the local router)."""
        with cls._shared_lock:
            conn = cls._shared.get(zenoh_arg)
            if conn is None or conn.closed:
                conn = cls._shared[zenoh_arg] = cls(zenoh_arg)
            return conn

    @classmethod
    def close_shared(cls) -> None:
        with cls._shared_lock:
            conns, cls._shared = list(cls._shared.values()), {}
        for conn in conns:
            conn.close()


def _id_order(drone_id: str) -> tuple[int, int, str]:
    """Numeric ids in numeric order, then the others by name."""
    return (0, int(drone_id), "") if drone_id.isdigit() else (1, 0, drone_id)


# An unclosed Zenoh session hangs the interpreter at exit: its callback threads are not daemons,
# and threading's shutdown joins them before atexit handlers run, so close there, before the join.
threading._register_atexit(Connection.close_shared)  # type: ignore[attr-defined]
