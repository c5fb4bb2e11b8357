"""What the cockpit shows, per drone: fed by Zenoh callbacks, read by the UI as frozen snapshots.

Every method takes the lock: callbacks run on Zenoh threads, the UI on its own.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field

from common import readout
from common.models import DriverStatus, Event, Pose, RrnStatus, StateFrame

MAX_TRACKED_COMMANDS = 256
TRAIL_MIN_STEP_M = 0.02


@dataclass(frozen=True)
class CommandRecord:
    token: str
    text: str
    sent_at: float
    outcome: str = "sent to router"
    ok: bool | None = None  # None while pending, then the outcome's verdict


@dataclass(frozen=True)
class Snapshot:
    """One drone, as the cockpit draws it; ages in s (None: never seen)."""

    id: str
    router: str  # connecting, up, lost
    pose: Pose | None
    pose_age: float | None
    state: StateFrame | None
    state_age: float | None
    status: DriverStatus | None
    status_age: float | None
    rrn: RrnStatus | None
    rrn_age: float | None
    driver_alive: bool | None
    trail: tuple[tuple[float, float], ...]
    last_command: CommandRecord | None
    sticks: CommandRecord | None
    rejected: tuple[str, ...]  # the driver's own refusals (grammar, state, fail-safe), newest last
    guard: tuple[str, ...]  # the guard's refusals and interventions, newest last (common.readout.guard)
    alarms: tuple[str, ...]
    link_event: str | None  # last link state reported in the events stream


@dataclass
class _Drone:
    id: str
    trail_limit: int
    pose: Pose | None = None
    pose_at: float | None = None
    state: StateFrame | None = None
    state_at: float | None = None
    status: DriverStatus | None = None
    status_at: float | None = None
    rrn: RrnStatus | None = None
    rrn_at: float | None = None
    driver_alive: bool | None = None
    link_event: str | None = None
    trail: deque[tuple[float, float]] = field(default_factory=deque)
    commands: OrderedDict[str, CommandRecord] = field(default_factory=OrderedDict)
    last_token: str | None = None
    rc_token: str | None = None
    rejected: deque[str] = field(default_factory=lambda: deque(maxlen=4))
    guard: deque[str] = field(default_factory=lambda: deque(maxlen=4))
    alarms: deque[str] = field(default_factory=lambda: deque(maxlen=4))


class Fleet:
    """The cockpit's model of every served drone."""

    def __init__(self, ids: list[str], trail_limit: int = 2000, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self._lock = threading.Lock()
        self._drones = {i: _Drone(i, trail_limit) for i in ids}
        self.router = "connecting"

    @property
    def ids(self) -> list[str]:
        return list(self._drones)

    def set_router(self, state: str) -> None:
        with self._lock:
            self.router = state

    def on_pose(self, pose: Pose) -> None:
        with self._lock:
            d = self._drones.get(pose.id)
            if d is None:
                return
            d.pose, d.pose_at = pose, self._clock()
            if not d.trail or _dist(d.trail[-1], (pose.x, pose.y)) >= TRAIL_MIN_STEP_M:
                d.trail.append((pose.x, pose.y))
                while len(d.trail) > d.trail_limit:
                    d.trail.popleft()

    def on_state(self, frame: StateFrame) -> None:
        with self._lock:
            d = self._drones.get(frame.id)
            if d is not None:
                d.state, d.state_at = frame, self._clock()

    def on_status(self, status: DriverStatus) -> None:
        with self._lock:
            d = self._drones.get(status.id)
            if d is not None:
                d.status, d.status_at = status, self._clock()

    def on_rrn(self, status: RrnStatus) -> None:
        with self._lock:
            d = self._drones.get(status.id)
            if d is not None:
                d.rrn, d.rrn_at = status, self._clock()

    def on_driver_alive(self, drone_id: str, alive: bool) -> None:
        with self._lock:
            d = self._drones.get(drone_id)
            if d is not None:
                d.driver_alive = alive

    def on_sent(self, drone_id: str, token: str, text: str) -> None:
        with self._lock:
            d = self._drones[drone_id]
            d.commands[token] = CommandRecord(token, text, self._clock())
            while len(d.commands) > MAX_TRACKED_COMMANDS:
                d.commands.popitem(last=False)
            if text.startswith("rc "):
                d.rc_token = token
            else:
                d.last_token = token

    def on_event(self, event: Event) -> None:
        with self._lock:
            d = self._drones.get(event.id)
            if d is None:
                return
            if (guard := readout.guard(event)) is not None:
                d.guard.append(guard)  # the guard's refusals too: the pilot sees them on the guard's line
            elif event.type == "rejected":
                d.rejected.append(f"{event.cmd or '?'}: {event.reason or 'no reason given'}")
            if event.type in ("failsafe", "battery", "stale", "fresh", "controller", "link"):
                d.alarms.append(_alarm_text(event))
            if event.type == "link" and event.state:
                d.link_event = event.state
            token = str(event.token) if event.token is not None else None
            if token and (rec := d.commands.get(token)) is not None:
                outcome, ok = _outcome(event)
                # a final verdict is not overwritten by a late progress event, except by a failure
                if outcome is not None and (rec.ok is None or ok is False):
                    d.commands[token] = CommandRecord(rec.token, rec.text, rec.sent_at, outcome, ok)

    def command(self, drone_id: str, token: str) -> CommandRecord | None:
        """What became of one of our commands (None once it has aged out of the table)."""
        with self._lock:
            return self._drones[drone_id].commands.get(token)

    def snapshot(self, drone_id: str) -> Snapshot:
        now = self._clock()
        with self._lock:
            d = self._drones[drone_id]
            return Snapshot(
                id=d.id,
                router=self.router,
                pose=d.pose,
                pose_age=_age(now, d.pose_at),
                state=d.state,
                state_age=_age(now, d.state_at),
                status=d.status,
                status_age=_age(now, d.status_at),
                rrn=d.rrn,
                rrn_age=_age(now, d.rrn_at),
                driver_alive=d.driver_alive,
                trail=tuple(d.trail),
                last_command=d.commands.get(d.last_token) if d.last_token else None,
                sticks=d.commands.get(d.rc_token) if d.rc_token else None,
                rejected=tuple(d.rejected),
                guard=tuple(d.guard),
                alarms=tuple(d.alarms),
                link_event=d.link_event,
            )

    def flying(self, drone_id: str) -> bool:
        """Whether the drone seems to be in the air, by the driver's word, else the twin's, else height."""
        s = self.snapshot(drone_id)
        if s.status is not None:
            return s.status.flying
        if s.pose is not None:
            return s.pose.flight_state.value not in ("Standby", "Unknown")
        if s.state is not None:
            return s.state.h > 0 or s.state.tof > 30
        return False


def _age(now: float, at: float | None) -> float | None:
    return None if at is None else max(0.0, now - at)


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5


def _outcome(event: Event) -> tuple[str | None, bool | None]:
    """(text, verdict) of an event about one of our commands; verdict None while still pending."""
    if event.type == "accepted":
        return "accepted", None
    if event.type == "sent":
        return "sent to drone", None
    if event.type == "retried":
        return f"retry {event.attempt or ''}".strip(), None
    if event.type == "answered":
        reply = (event.reply or "").strip()
        ok = not reply.lower().startswith("error")
        rtt = f" ({event.rtt_ms:.0f} ms)" if event.rtt_ms is not None else ""
        return f"answered {reply or '(empty)'}{rtt}", ok
    if event.type == "rejected":
        return f"rejected: {event.reason or '?'}", False
    if event.type == "failed":
        return f"failed: {event.reason or '?'}", False
    return None, None


def _alarm_text(event: Event) -> str:
    parts: list[str] = [event.type]
    for value in (event.action, event.state, event.reason):
        if value:
            parts.append(str(value))
    if event.level is not None:
        parts.append(f"{event.level}%")
    return " ".join(parts)
