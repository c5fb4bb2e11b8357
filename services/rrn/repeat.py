"""Repeating a route, open or closed loop: pure decisions, clock and poses passed in.

The node feeds a Repeater the twin's latest pose (`tick`) and the driver's
outcome events (`on_outcome`); the Repeater returns the commands to send.

Both modes, before each step: the twin's pose must be fresh and within the
validation radius of the pose recorded with that step; if not, `stop`
(hover) is sent at once, the repeat is `aborted` with the step and the
deviation, and nothing more is flown. Each answered command's outcome
(answered / failed / rejected event, matched by token) is awaited before the
next command.

- open loop (the thesis's method): the recorded commands, verbatim, with
  the recorded time gaps between them.
- closed loop (default): no time gaps; each translation (`forward`, `up`,
  `go`, `curve`, ...) becomes a `go` from the twin's pose to the pose where
  the recorded step ended, in the drone's body frame; each rotation becomes
  `cw`/`ccw` to the recorded end yaw; and before every step in the air, a
  `go` steers back to the pose recorded with that step; the check comes
  after these corrections.
  `go` cannot move less than 20 cm (the SDK refuses a `go` with x, y, z all
  within -20..20), so what is left (and anything the `go` missed) is held
  out with the sticks: `rc` velocities proportional to the twin's error
  plus its integral (a steady drift that the twin sees, through pad fixes,
  would otherwise leave the drone short of the pose by drift / gain), until
  within `hold_tolerance` and then `settle_s` more (the drone is held, not
  left to drift while the twin's pose settles), or `hold_timeout_s`; then
  `rc 0 0 0 0` and the check at once.
  `rc` steps are replayed as recorded in both modes.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Literal

from pydantic import Field

from common import goto, sdk
from common.angles import wrap_deg
from common.config import Section
from common.models import Command
from services.rrn.route import Pose4, Route, Step

log = logging.getLogger(__name__)

Mode = Literal["open", "closed"]
OutcomeKind = Literal["answered", "failed", "rejected"]
RepeatState = Literal["repeating", "aborted", "done"]

TRANSLATIONS = sdk.STRAIGHT_MOVES | {"go", "curve"}
SOURCE = "rrn"


@dataclass(frozen=True)
class Fix:
    """The twin's latest pose, as the repeater sees it."""

    t: float  # Unix s
    pose: Pose4
    airborne: bool
    stale: bool


class Settings(Section):
    """How a repeat flies and checks; RrnConfig is these fields and the service's own."""

    validation_radius: float = Field(0.3, gt=0.0, le=5.0)  # m: a repeat aborts to a hover beyond it
    correction_speed: int = Field(60, ge=10, le=100)  # cm/s of closed-loop `go` corrections
    move_speed: int = Field(100, ge=10, le=100)  # cm/s of converted moves when the route sets no `speed`
    max_corrections: int = Field(2, ge=0, le=10)  # closed-loop corrections per step
    settle_s: float = Field(0.4, ge=0.0, le=5.0)  # wait after each answer, so the twin's pose catches up
    pose_max_age_s: float = Field(1.0, gt=0.0, le=10.0)  # older twin poses count as stale
    outcome_timeout_s: float = Field(30.0, gt=0.0, le=300.0)  # no answer within it: abort
    hold_tolerance: float = Field(0.05, ge=0.0, le=1.0)  # m: the stick hold ends this close (0: none)
    hold_timeout_s: float = Field(4.0, ge=0.0, le=30.0)
    hold_gain: float = Field(1.2, gt=0.0, le=5.0)  # 1/s: stick velocity per metre of error
    hold_integral_gain: float = Field(0.6, ge=0.0, le=5.0)  # 1/s^2: stick velocity per metre-second of error
    hold_max_speed: float = Field(0.3, gt=0.0, le=1.0)  # m/s
    rc_full_speed: float = Field(1.0, gt=0.0)  # m/s of a full stick (100), horizontal
    rc_full_climb: float = Field(0.8, gt=0.0)  # m/s of a full stick, vertical
    rc_period_s: float = Field(0.1, gt=0.0)  # the hold sends sticks at most this often


@dataclass(frozen=True)
class Outcome:
    token: str | int
    kind: OutcomeKind
    detail: str | None = None  # the reply (answered) or the reason (failed, rejected)


def body_offset_cm(current: Pose4, target: Pose4) -> tuple[int, int, int]:
    """The world-frame offset to `target`, in the drone's body frame (x forward, y left, z up), whole cm."""
    forward, left, up = goto.body_cm(
        target.x - current.x, target.y - current.y, target.z - current.z, current.yaw
    )
    return round(forward), round(left), round(up)


def go_commands(current: Pose4, target: Pose4, speed: int) -> list[Command]:
    """`go` commands that fly from `current` to `target` (common.goto's legs of the whole-cm offset)."""
    return goto.go_legs(body_offset_cm(current, target), speed, SOURCE)


def rotation_to(current_yaw: float, target_yaw: float) -> Command | None:
    """`cw`/`ccw` by the shorter way to `target_yaw` (counter-clockwise positive); None under 1 deg."""
    delta = wrap_deg(target_yaw - current_yaw)
    degrees = round(abs(delta))
    if degrees < 1:
        return None
    return Command(cmd=sdk.TURNS[1 if delta > 0 else -1], args=(degrees,), source=SOURCE)


def hold_sticks(
    current: Pose4, target: Pose4, s: Settings, push: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> Command:
    """`rc` sticks towards `target` at a speed proportional to the distance, plus `push` (world m/s), capped."""
    dx, dy, dz = target.x - current.x, target.y - current.y, target.z - current.z
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    k = min(s.hold_gain * dist, s.hold_max_speed) / dist if dist > 1e-9 else 0.0
    vx, vy, vz = k * dx + push[0], k * dy + push[1], k * dz + push[2]
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    if speed > s.hold_max_speed:
        vx, vy, vz = (v * s.hold_max_speed / speed for v in (vx, vy, vz))
    yaw = math.radians(current.yaw)
    forward = math.cos(yaw) * vx + math.sin(yaw) * vy
    left = -math.sin(yaw) * vx + math.cos(yaw) * vy

    def stick(v: float, full: float) -> int:
        return max(-100, min(100, round(100.0 * v / full)))

    return Command(
        cmd="rc",
        args=(stick(-left, s.rc_full_speed), stick(forward, s.rc_full_speed), stick(vz, s.rc_full_climb), 0),
        source=SOURCE,
    )


def refusal(route: Route, fix: Fix | None, now: float, settings: Settings) -> str | None:
    """Why a repeat of `route` may not start now, or None if it may."""
    if fix is None:
        return "no pose from the twin yet"
    if fix.stale or now - fix.t > settings.pose_max_age_s:
        return f"twin pose is stale ({now - fix.t:.1f} s old)"
    here = "air" if fix.airborne else "ground"
    if here != route.start_state:
        return f"route starts on the {route.start_state} but the drone is {'in the air' if fix.airborne else 'on the ground'}"
    deviation = fix.pose.distance(route.start)
    if deviation > settings.validation_radius:
        return (
            f"drone is {deviation:.2f} m from the route's start pose "
            f"(validation radius {settings.validation_radius:.2f} m)"
        )
    return None


@dataclass
class Repeater:
    """One repeat of one route; `start` first, then `tick` and `on_outcome` until it is no longer repeating."""

    route: Route
    mode: Mode
    settings: Settings
    token_prefix: str
    state: RepeatState = "repeating"
    step: int = 0
    deviation: float | None = None
    reason: str | None = None
    deviations: list[float | None] = field(default_factory=list)  # per step, at its check
    final_deviation: float | None = None  # after the last step, against the route's end pose
    sent: list[Command] = field(default_factory=list)
    _phase: Literal["wait", "outcome", "hold", "final"] = "wait"
    _ready_at: float = 0.0
    _queue: list[Command] = field(default_factory=list)
    _purpose: Literal["correct", "step"] = "step"
    _waiting: Command | None = None
    _deadline: float = 0.0
    _step_sent_at: float = 0.0
    _corrections: int = 0
    _held: bool = False
    _hold_until: float = 0.0
    _hold_release: float | None = None  # once within tolerance: when the hold lets go
    _hold_sum: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m s: the integral of the error, world frame
    _last_rc: float = -1e9
    _speed: int = 0
    _serial: int = 0

    def __post_init__(self) -> None:
        self.deviations = [None] * len(self.route.steps)
        self._speed = self.settings.move_speed

    @property
    def steps(self) -> int:
        return len(self.route.steps)

    def start(self, now: float, fix: Fix | None) -> list[Command]:
        log.info("route %s: repeat %s loop, %d steps", self.route.name, self.mode, self.steps)
        self._ready_at = now
        return self.tick(now, fix)

    def tick(self, now: float, fix: Fix | None) -> list[Command]:
        if self.state != "repeating":
            return []
        if self._phase == "outcome":
            if now > self._deadline:
                assert self._waiting is not None
                return self._abort(
                    f"no answer to {self._waiting.sdk_text()!r} within {self.settings.outcome_timeout_s:.0f} s",
                    True,
                )
            return []
        if self._phase != "hold" and now < self._ready_at:
            return []
        if fix is None or fix.stale or now - fix.t > self.settings.pose_max_age_s:
            return self._abort("twin pose is stale", True)
        if self._phase == "hold":
            return self._hold(now, fix)
        if self._phase == "final":
            if self.route.end is not None:
                self.final_deviation = fix.pose.distance(self.route.end)
                self.deviation = self.final_deviation
            self.state = "done"
            log.info("route %s: done, final deviation %s", self.route.name, _m(self.final_deviation))
            return []
        return self._check(now, fix)

    def on_outcome(self, now: float, outcome: Outcome) -> list[Command]:
        if self.state != "repeating" or self._phase != "outcome" or self._waiting is None:
            return []
        if outcome.token != self._waiting.token:
            return []
        text = self._waiting.sdk_text()
        if outcome.kind == "rejected":
            return self._abort(f"driver rejected {text!r}: {outcome.detail}", True)
        if outcome.kind == "failed":
            # Unanswered, the move may or may not have flown (the driver does not repeat it and
            # keeps the drone in the air): hover where it is. Where the driver lands instead (an
            # error answer, a lost link), it lets no stop supersede the landing.
            return self._abort(f"{text!r} failed: {outcome.detail}", True)
        if (outcome.detail or "").strip().lower().startswith("error"):
            return self._abort(f"drone answered {outcome.detail!r} to {text!r}", False)
        self._waiting = None
        return self._next_in_queue(now)

    def pilot(self, now: float, text: str) -> list[Command]:
        """A pilot's command: the pilot always wins, so the repeat ends and nothing is sent over it."""
        return self._abort(f"pilot command {text!r}", False)

    def abort(self, now: float, reason: str) -> list[Command]:
        return self._abort(reason, True)

    # -- internals ------------------------------------------------------------

    def _check(self, now: float, fix: Fix) -> list[Command]:
        step = self.route.steps[self.step]
        error = fix.pose.distance(step.pose)
        if self._may_correct(step, fix):
            if self._corrections < self.settings.max_corrections:
                corrections = go_commands(fix.pose, step.pose, self.settings.correction_speed)
                if corrections:
                    self._corrections += 1
                    return self._send_queue(now, "correct", corrections)
            if not self._held and error > self.settings.hold_tolerance > 0.0:
                self._held = True
                self._phase = "hold"
                self._hold_until = now + self.settings.hold_timeout_s
                self._hold_release = None
                self._hold_sum = (0.0, 0.0, 0.0)
                self._last_rc = now
                return self._hold(now, fix)
        self.deviation = error
        self.deviations[self.step] = error
        if error > self.settings.validation_radius:
            return self._abort(
                f"deviation {error:.2f} m > validation radius {self.settings.validation_radius:.2f} m "
                f"before step {self.step} ({step.command.sdk_text()})",
                True,
            )
        self._step_sent_at = now
        return self._send_queue(now, "step", self._plan(step, fix))

    def _hold(self, now: float, fix: Fix) -> list[Command]:
        s = self.settings
        target = self.route.steps[self.step].pose
        if self._hold_release is None and fix.pose.distance(target) <= s.hold_tolerance:
            self._hold_release = now + s.settle_s
        if now >= self._hold_until or (self._hold_release is not None and now >= self._hold_release):
            self._phase = "wait"
            self._ready_at = now  # held through the settling: check at once
            return self._stamp([Command(cmd="rc", args=(0, 0, 0, 0), source=SOURCE)])
        dt = now - self._last_rc
        if dt < s.rc_period_s:
            return []
        self._last_rc = now
        error = (target.x - fix.pose.x, target.y - fix.pose.y, target.z - fix.pose.z)
        # The integral pushes at most half the stick speed: enough for a drift, not a wind-up.
        cap = 0.5 * s.hold_max_speed / s.hold_integral_gain if s.hold_integral_gain > 0.0 else 0.0
        sx, sy, sz = (max(-cap, min(cap, a + e * dt)) for a, e in zip(self._hold_sum, error))
        self._hold_sum = (sx, sy, sz)
        ki = s.hold_integral_gain
        push = (ki * sx, ki * sy, ki * sz)
        return self._stamp([hold_sticks(fix.pose, target, s, push)])

    def _stamp(self, commands: list[Command]) -> list[Command]:
        out = []
        for c in commands:
            self._serial += 1
            c = c.model_copy(update={"token": f"{self.token_prefix}-{self._serial}"})
            self.sent.append(c)
            out.append(c)
        return out

    def _may_correct(self, step: Step, fix: Fix) -> bool:
        return self.mode == "closed" and fix.airborne and step.command.cmd != "rc"

    def _plan(self, step: Step, fix: Fix) -> list[Command]:
        recorded = step.command.model_copy(update={"source": SOURCE, "token": None})
        if step.command.cmd == "speed":
            self._speed = int(step.command.args[0])
        if self.mode == "open":
            return [recorded]
        target = self.route.end_pose_of(step.index)
        if target is None:
            return [recorded]
        if step.command.cmd in TRANSLATIONS:
            speed = int(step.command.args[-1]) if step.command.cmd in ("go", "curve") else self._speed
            return go_commands(fix.pose, target, min(speed, 100)) or [recorded]
        if step.command.spec.turn and int(step.command.args[0]) <= 180:
            turn = rotation_to(fix.pose.yaw, target.yaw)
            return [turn] if turn is not None else []
        return [recorded]

    def _send_queue(
        self, now: float, purpose: Literal["correct", "step"], commands: list[Command]
    ) -> list[Command]:
        self._purpose = purpose
        self._queue = list(commands)
        return self._next_in_queue(now)

    def _next_in_queue(self, now: float) -> list[Command]:
        out: list[Command] = []
        while self._queue:
            command = self._stamp([self._queue.pop(0)])[0]
            out.append(command)
            if command.answered:
                self._waiting = command
                self._phase = "outcome"
                self._deadline = now + self.settings.outcome_timeout_s
                return out
        self._finish_part(now)
        return out

    def _finish_part(self, now: float) -> None:
        self._phase = "wait"
        settle = now + self.settings.settle_s
        if self._purpose == "correct":
            self._ready_at = settle
            return
        step = self.route.steps[self.step]
        gap = self._gap_after(self.step)
        if step.command.cmd == "rc":
            self._ready_at = self._step_sent_at + gap
        elif self.mode == "open":
            self._ready_at = max(self._step_sent_at + gap, settle)
        else:
            self._ready_at = settle
        self.step += 1
        self._corrections = 0
        self._held = False
        if self.step >= self.steps:
            self.step = self.steps - 1
            self._phase = "final"
            self._ready_at = settle

    def _gap_after(self, index: int) -> float:
        if index + 1 < len(self.route.steps):
            return self.route.steps[index + 1].t - self.route.steps[index].t
        return 0.0

    def _abort(self, reason: str, send_stop: bool) -> list[Command]:
        self.state = "aborted"
        self.reason = reason
        self._queue = []
        self._waiting = None
        log.warning("route %s: aborted at step %d: %s", self.route.name, self.step, reason)
        if not send_stop:
            return []
        return self._stamp([Command(cmd="stop", source=SOURCE)])


def _m(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f} m"
