"""One drone's record-and-repeat: recording, repeating and status behind one lock. No Zenoh here.

The node hands in decoded messages and the clock's ticks; each call returns
the Effects to publish (commands, events) and whether the status changed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

from pydantic import ValidationError

from common import codec
from common.codec import Rejection
from common.models import Command, Event, FlightState, Pose, RoutePoint, RrnRoute, RrnState, RrnStatus
from services.rrn.config import RrnConfig
from services.rrn.control import Control, ControlError, parse_control
from services.rrn.frames import moved_to
from services.rrn.models import RouteInfo
from services.rrn.recorder import RRN_SOURCE, RouteRecorder
from services.rrn.repeat import Fix, Mode, Outcome, Repeater, refusal
from services.rrn.route import Pose4, Route, RouteError, RouteStore, RouteWriter, StartState, load_route

log = logging.getLogger(__name__)

GROUND_STATES = frozenset({FlightState.STANDBY})
GROUND_HEIGHT_M = 0.2  # with an Unknown flight state, lower than this counts as on the ground
TOKEN_CACHE = 64


def fix_of(pose: Pose) -> Fix:
    if pose.flight_state in GROUND_STATES:
        airborne = False
    elif pose.flight_state is FlightState.UNKNOWN:
        airborne = pose.z > GROUND_HEIGHT_M
    else:
        airborne = True
    return Fix(pose.t, Pose4(pose.x, pose.y, pose.z, pose.yaw), airborne, pose.stale)


@dataclass
class Effects:
    """What one input made the drone's rrn do: commands to send, events to publish, a status change."""

    commands: list[Command] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    status_changed: bool = False


class DroneRrn:
    def __init__(self, drone_id: str, cfg: RrnConfig, clock: Callable[[], float] = time.time):
        self.id = drone_id
        self.cfg = cfg
        self.store = RouteStore(cfg.routes_dir, drone_id)
        self._clock = clock
        self._lock = threading.RLock()
        self._fix: Fix | None = None
        self._pose_payload: bytes | None = None  # the twin's latest pose, as it came
        self._decoded_payload: bytes | None = None  # the payload _fix was decoded from
        self._recorder: RouteRecorder | None = None
        self._writer: RouteWriter | None = None
        self._repeater: Repeater | None = None
        self._runs = 0
        self._tokens: OrderedDict[str | int, Command] = OrderedDict()
        self._state: RrnState = "idle"
        self._route: str | None = None
        self._mode: Mode | None = None
        self._steps: int | None = None
        self._reason: str | None = None
        self._recorded: list[Pose4] = []  # the start pose and the pose of each step recorded so far

    # ---- inputs -----------------------------------------------------------

    def on_pose_payload(self, payload: bytes) -> None:
        """The twin's pose as it came (10 Hz): decoded at once while recording or repeating, else kept.

        An idle rrn needs no pose until a record or repeat starts, which decodes the latest one; one
        attribute store is all the stream costs it meanwhile. A payload that does not decode is
        logged and the fix stays the last one decoded.
        """
        self._pose_payload = payload  # one reference store, atomic: no lock on the idle path
        if self._recorder is not None or self.repeating:
            with self._lock:
                self._current_fix()

    def on_cmd(self, decoded: Command | Rejection) -> Effects:
        """A sample on tello/<id>/cmd: a pilot's flight command ends a repeat (the pilot always wins).

        Reads, `speed` and undecodable samples do not fly the drone, so they leave a repeat alone.
        """
        with self._lock:
            if not isinstance(decoded, Command):
                return Effects()
            if decoded.token is not None:
                self._tokens[decoded.token] = decoded
                while len(self._tokens) > TOKEN_CACHE:
                    self._tokens.popitem(last=False)
            flies = decoded.spec.moves or decoded.cmd == "emergency"
            if decoded.source == RRN_SOURCE or not flies or not self.repeating:
                return Effects()
            assert self._repeater is not None
            self._repeater.pilot(self._clock(), decoded.sdk_text())
            return self._follow_repeat()

    def on_event(self, event: Event) -> Effects:
        with self._lock:
            if event.type == "accepted" and self._recorder is not None:
                self._record(event)
                return Effects(status_changed=True)
            if (
                event.type in ("answered", "failed", "rejected")
                and self.repeating
                and event.token is not None
            ):
                assert self._repeater is not None
                detail = event.reply if event.type == "answered" else event.reason
                commands = self._repeater.on_outcome(self._clock(), Outcome(event.token, event.type, detail))
                return self._follow_repeat(commands)
            return Effects()

    def on_control(self, payload: bytes) -> Effects:
        """A control message for this drone alone; a fleet repeat (`on ID ...`) goes through FleetRrn."""
        control = self.parse(payload)
        return self.control(control) if isinstance(control, Control) else control

    def parse(self, payload: bytes) -> Control | Effects:
        """The control message, or the Effects of refusing one that means nothing."""
        try:
            return parse_control(payload)
        except ControlError as exc:
            log.warning("drone %s: rrn/control: %s", self.id, exc)
            return Effects(events=[self._event("rejected", f"rrn/control: {exc}")])

    def control(self, control: Control) -> Effects:
        with self._lock:
            return self._control(control)

    def repeat_from_here(self, route: Route, mode: Mode) -> Effects:
        """Repeat `route` (any drone's) moved and turned to start where this drone stands now."""
        with self._lock:
            if self._recorder is not None:
                return self._refuse(
                    "repeat", f"recording {self._route} in progress: stop it first", route.name, mode
                )
            if self.repeating:
                return Effects(events=[self._event("rejected", f"already repeating {self._route}")])
            fix = self._current_fix()
            if fix is None:
                return self._refuse("repeat", "no pose from the twin yet", route.name, mode)
            return self._repeat(moved_to(route, fix.pose), mode)

    def refused(self, reason: str) -> Effects:
        """An `rrn` event that refuses a request, leaving whatever this drone does as it is."""
        log.warning("drone %s: %s", self.id, reason)
        return Effects(events=[self._event("refused", reason)])

    def tick(self) -> Effects:
        with self._lock:
            if not self.repeating:
                return Effects()
            assert self._repeater is not None
            return self._follow_repeat(self._repeater.tick(self._clock(), self._current_fix()))

    # ---- answers ------------------------------------------------------------

    @property
    def repeating(self) -> bool:
        return self._repeater is not None and self._repeater.state == "repeating"

    def status(self) -> RrnStatus:
        with self._lock:
            rep = self._repeater
            step = deviation = None
            if rep is not None and self._state in ("repeating", "aborted", "done"):
                step, deviation = rep.step, rep.deviation
            elif self._recorder is not None:
                step = self._recorder.commands
            return RrnStatus(
                id=self.id,
                t=self._clock(),
                state=self._state,
                route=self._route,
                mode=self._mode,
                step=step,
                steps=self._steps,
                deviation=deviation,
                reason=self._reason,
            )

    def route_view(self) -> RrnRoute:
        """The route being repeated (as moved for this drone) or recorded; no points when neither."""
        with self._lock:
            rep = self._repeater
            target: int | None = None
            if rep is not None and self.repeating:
                poses = [rep.route.start, *(s.pose for s in rep.route.steps)]
                if rep.route.end is not None:
                    poses.append(rep.route.end)
                target = min(rep.step + 1, len(poses) - 1)  # points[0] is the start, step k is k + 1
            elif self._recorder is not None:
                poses = list(self._recorded)
            else:
                poses = []
            return RrnRoute(
                id=self.id,
                t=self._clock(),
                state=self._state,
                route=self._route if poses else None,
                points=[RoutePoint(x=p.x, y=p.y, z=p.z, yaw=p.yaw) for p in poses],
                target=target,
                validation_radius=self.cfg.validation_radius,
            )

    def routes(self) -> list[RouteInfo]:
        out: list[RouteInfo] = []
        for name in self.store.names():
            path = self.store.path_of(name)
            try:
                out.append(RouteInfo.of(load_route(path)))
            except RouteError as exc:
                out.append(
                    RouteInfo(
                        name=name, created=None, commands=None, start=None, path=str(path), error=str(exc)
                    )
                )
        return out

    def close(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.close()

    # ---- internals ------------------------------------------------------------

    def _current_fix(self) -> Fix | None:
        """The fix of the latest pose (under the lock): decodes a payload that came since the last call."""
        payload = self._pose_payload
        if payload is not None and payload is not self._decoded_payload:
            self._decoded_payload = payload
            try:
                self._fix = fix_of(codec.decode(payload, Pose))
            except codec.DecodeError as exc:
                log.warning("drone %s: twin pose not decoded, the last one stays: %s", self.id, exc)
        return self._fix

    def _control(self, control: Control) -> Effects:
        if control.action == "record":
            return self._start_recording(control.route)
        if control.action == "repeat":
            return self._start_repeat(control.route or "last", control.mode or self.cfg.mode)
        if self._recorder is not None:
            return self._stop_recording()
        if self.repeating:
            assert self._repeater is not None
            commands = self._repeater.abort(self._clock(), f"{control.action} on rrn/control")
            return self._follow_repeat(commands)
        return Effects()

    def _start_recording(self, name: str | None) -> Effects:
        if self._recorder is not None:
            return Effects(events=[self._event("rejected", f"already recording {self._route}")])
        if self.repeating:
            return Effects(events=[self._event("rejected", f"cannot record while repeating {self._route}")])
        now = self._clock()
        fix = self._current_fix()
        if fix is None or fix.stale or now - fix.t > self.cfg.pose_max_age_s:
            return self._refuse("record", "the twin's pose is not fresh: is the twin running?")
        try:
            name = name or self.store.new_name(now)
            path = self.store.path_of(name)
            if path.exists():
                raise RouteError(f"route {name!r} exists already")
        except RouteError as exc:
            return self._refuse("record", str(exc))
        start_state: StartState = "air" if fix.airborne else "ground"
        self._writer = RouteWriter(path, self.id, now, start_state, fix.pose)
        self._recorder = RouteRecorder(self.id, name, self._writer, now, start_state)
        self._recorded = [fix.pose]
        self._repeater = None
        self._set("recording", route=name, mode=None, steps=None, reason=None)
        log.info("drone %s: recording route %s from the %s", self.id, name, start_state)
        return Effects(
            events=[self._event("recording", f"route {name} ({start_state})")], status_changed=True
        )

    def _record(self, event: Event) -> None:
        fix = self._current_fix()
        assert self._recorder is not None and fix is not None
        command = self._tokens.get(event.token) if event.token is not None else None
        if event.cmd:
            try:
                command = Command.from_text(event.cmd, source=event.source, token=event.token)
            except (ValidationError, ValueError):
                log.warning("drone %s: accepted command %r does not parse; not recorded", self.id, event.cmd)
                return
        if command is None:
            log.warning("drone %s: accepted event without command text or known token; not recorded", self.id)
            return
        if command.source is None and event.source is not None:
            command = command.model_copy(update={"source": event.source})
        if self._recorder.on_accepted(event.t, command, fix.pose):
            self._recorded.append(fix.pose)

    def _stop_recording(self) -> Effects:
        assert self._recorder is not None and self._writer is not None
        rec, writer = self._recorder, self._writer
        self._recorder = self._writer = None
        fix = self._current_fix()
        end = fix.pose if fix is not None else Pose4(0.0, 0.0, 0.0, 0.0)
        if rec.commands == 0:
            writer.close()
            writer.path.unlink(missing_ok=True)
            self._set("idle", route=None, steps=None, reason="nothing recorded: no command was accepted")
            return Effects(
                events=[self._event("recording", f"route {rec.name}: nothing recorded, discarded")],
                status_changed=True,
            )
        rec.stop(self._clock(), end)
        self._set("idle", route=rec.name, steps=rec.commands, reason=None)
        log.info("drone %s: route %s recorded, %d commands", self.id, rec.name, rec.commands)
        return Effects(
            events=[self._event("recording", f"route {rec.name} recorded: {rec.commands} commands")],
            status_changed=True,
        )

    def _start_repeat(self, name: str, mode: Mode) -> Effects:
        if self._recorder is not None:
            return self._refuse("repeat", f"recording {self._route} in progress: stop it first", name, mode)
        if self.repeating:
            return Effects(events=[self._event("rejected", f"already repeating {self._route}")])
        try:
            route = self.store.load(name)
        except RouteError as exc:
            return self._refuse("repeat", str(exc), name, mode)
        return self._repeat(route, mode)

    def _repeat(self, route: Route, mode: Mode) -> Effects:
        now = self._clock()
        fix = self._current_fix()
        reason = refusal(route, fix, now, self.cfg)
        if reason is not None:
            return self._refuse("repeat", reason, route.name, mode)
        self._runs += 1
        self._repeater = Repeater(route, mode, self.cfg, f"rrn-{self.id}-{self._runs}")
        self._set("repeating", route=route.name, mode=mode, steps=len(route.steps), reason=None)
        out = self._follow_repeat(self._repeater.start(now, fix))
        out.events.insert(
            0, self._event("started", f"repeat {route.name} ({mode} loop, {len(route.steps)} steps)")
        )
        return out

    def _follow_repeat(self, commands: list[Command] | None = None) -> Effects:
        """Bring the status in line with the repeater after it acted."""
        rep = self._repeater
        assert rep is not None
        out = Effects(commands=list(commands or []), status_changed=True)
        if rep.state == "repeating" or self._state != "repeating":
            return out
        self._set(rep.state, reason=rep.reason)
        if rep.state == "aborted":
            out.events.append(self._event("aborted", f"{rep.route.name} step {rep.step}: {rep.reason}"))
        else:
            out.events.append(
                self._event(
                    "done",
                    f"{rep.route.name}: final deviation "
                    + ("n/a" if rep.deviation is None else f"{rep.deviation:.2f} m"),
                )
            )
        return out

    def _refuse(self, what: str, reason: str, route: str | None = None, mode: Mode | None = None) -> Effects:
        log.warning("drone %s: %s refused: %s", self.id, what, reason)
        self._repeater = None
        self._set("refused", route=route, mode=mode, steps=None, reason=f"{what} refused: {reason}")
        return Effects(events=[self._event("refused", f"{what} refused: {reason}")], status_changed=True)

    def _set(self, state: RrnState, **fields: object) -> None:
        self._state = state
        for k, v in fields.items():
            setattr(self, f"_{k}", v)

    def _event(self, action: str, reason: str) -> Event:
        return Event(type="rrn", id=self.id, t=self._clock(), action=action, reason=reason, source=RRN_SOURCE)
