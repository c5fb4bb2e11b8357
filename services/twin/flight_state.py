"""Flight-state classification (the thesis's table) from motion and the commands seen; pure.

Two layers. A phase (ground, taking off, in the air, landing) follows the
commands seen (`takeoff`, `land`, `emergency`, and their outcomes) and the
height. In the air, the state is the dominant smoothed body-frame motion:
each axis has an enter and a lower exit threshold, and a new state must hold
for `confirm_frames` frames, so that sensor noise does not make it flicker.
Command-driven changes (takeoff, land) take effect at once: they are not noise.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple

from common.models import FlightState
from services.twin.config import TwinConfig


class Motion(NamedTuple):
    """What the classifier needs from one estimate (a NamedTuple: built every frame, it must be cheap)."""

    t: float  # s
    v_forward: float  # m/s, body frame
    v_left: float
    vz: float  # m/s, up positive
    yaw_rate: float  # deg/s, CCW positive
    height: float  # m above the start height


class Phase(Enum):
    GROUND = "ground"
    TAKEOFF = "takeoff"
    AIR = "air"
    LANDING = "landing"


_MOVES = (
    (FlightState.MOVING_FORWARDS, FlightState.MOVING_BACKWARDS),
    (FlightState.MOVING_LEFT, FlightState.MOVING_RIGHT),
    (FlightState.RISING, FlightState.SINKING),
    (FlightState.ROTATING_CCW, FlightState.ROTATING_CW),
)


class FlightStateClassifier:
    def __init__(self, cfg: TwinConfig):
        self._cfg = cfg
        self.phase = Phase.GROUND
        self.state = FlightState.UNKNOWN
        self._takeoff_seen: float | None = None
        self._land_ended = False  # the land failed or was superseded (a stop) while the drone came down
        self._smooth = [0.0, 0.0, 0.0, 0.0]  # forward, left, up, yaw rate
        self._last_t: float | None = None
        self._candidate: FlightState | None = None
        self._count = 0
        # Per axis of _smooth: the (positive, negative) states and the enter and exit thresholds.
        self._axes = tuple(
            zip(
                _MOVES,
                (cfg.move_enter, cfg.move_enter, cfg.climb_enter, cfg.turn_enter),
                (cfg.move_exit, cfg.move_exit, cfg.climb_exit, cfg.turn_exit),
            )
        )

    @property
    def airborne(self) -> bool:
        return self.phase is not Phase.GROUND

    def command(self, name: str, t: float) -> None:
        """A command seen on its way to the drone (on tello/<id>/cmd, or a `sent` event)."""
        if name == "takeoff" and self.phase in (Phase.GROUND, Phase.LANDING):
            self._takeoff_seen = t
            self._enter(Phase.TAKEOFF, FlightState.TAKING_OFF)
        elif name in ("land", "emergency") and self.phase in (Phase.TAKEOFF, Phase.AIR):
            self._land_ended = False
            self._enter(Phase.LANDING, FlightState.LANDING)

    def outcome(self, name: str, kind: str, reply: str | None) -> None:
        """A command's outcome from tello/<id>/events (`answered`, `rejected`, `failed`)."""
        ok = kind == "answered" and (reply or "").strip().lower() == "ok"
        refused = kind in ("rejected", "failed") or (kind == "answered" and not ok)
        if name == "takeoff" and self.phase is Phase.TAKEOFF:
            if ok:
                self._enter(Phase.AIR, FlightState.HOVERING)
            elif refused and self._smooth[2] < self._cfg.climb_exit:
                self._enter(Phase.GROUND, FlightState.STANDBY)
        elif name == "land" and self.phase is Phase.LANDING:
            if ok:
                self._enter(Phase.GROUND, FlightState.STANDBY)
            elif refused and self._smooth[2] > -self._cfg.climb_exit:
                self._enter(Phase.AIR, FlightState.HOVERING)  # still up there, not coming down
            elif refused:
                self._land_ended = True  # coming down still: in the air again once it stops sinking

    def mark_stale(self) -> FlightState:
        """No fresh state: the flight state is Unknown until frames return (the phase is kept)."""
        self.state = FlightState.UNKNOWN
        self._candidate, self._count = None, 0
        return self.state

    def update(self, m: Motion) -> FlightState:
        self._smooth_in(m)
        cfg = self._cfg
        vf, vl, vz, _ = self._smooth
        still = abs(vz) < cfg.climb_exit and abs(vf) < cfg.move_exit and abs(vl) < cfg.move_exit
        down = m.height <= cfg.ground_height and still
        if self.phase is Phase.GROUND:
            if m.height > cfg.airborne_height:
                self.phase = Phase.AIR  # flying without a takeoff seen (e.g. the twin started mid-flight)
            else:
                return self._set(FlightState.STANDBY)
        elif self.phase is Phase.TAKEOFF:
            expired = self._takeoff_seen is None or m.t - self._takeoff_seen > cfg.command_hint_s
            if m.height >= cfg.takeoff_height and abs(vz) < cfg.climb_exit:
                self.phase = Phase.AIR
            elif expired and down:
                return self._enter(Phase.GROUND, FlightState.STANDBY)
            else:
                return self._set(FlightState.TAKING_OFF)
        elif self.phase is Phase.LANDING:
            if down:
                return self._enter(Phase.GROUND, FlightState.STANDBY)
            if self._land_ended and vz > -cfg.climb_exit:
                return self._enter(Phase.AIR, FlightState.HOVERING)
            return self._set(FlightState.LANDING)
        elif down:
            return self._enter(Phase.GROUND, FlightState.STANDBY)  # landed without a land seen
        return self._confirm(self._motion_state())

    def _smooth_in(self, m: Motion) -> None:
        dt = 0.1 if self._last_t is None else max(0.0, m.t - self._last_t)
        self._last_t = m.t
        tau = self._cfg.smoothing_s
        alpha = 1.0 if tau <= 0.0 else min(1.0, dt / tau)
        f, left, up, turn = self._smooth
        self._smooth = [
            f + alpha * (m.v_forward - f),
            left + alpha * (m.v_left - left),
            up + alpha * (m.vz - up),
            turn + alpha * (m.yaw_rate - turn),
        ]

    def _motion_state(self) -> FlightState:
        """The dominant motion, each axis relative to its enter threshold.

        The current motion holds while above its exit threshold, unless another
        axis clearly dominates (half as far again past its own threshold).
        """
        best, best_ratio = FlightState.HOVERING, 1.0
        current_ratio: float | None = None
        for ((pos, neg), e, x), value in zip(self._axes, self._smooth):
            state = pos if value > 0 else neg
            ratio = abs(value) / e
            if state is self.state and abs(value) >= x:
                current_ratio = ratio
            elif ratio >= best_ratio:
                best, best_ratio = state, ratio
        if current_ratio is not None and (best is FlightState.HOVERING or best_ratio < 1.5 * current_ratio):
            return self.state
        return best

    def _confirm(self, candidate: FlightState) -> FlightState:
        if candidate is self.state:
            self._candidate, self._count = None, 0
            return self.state
        if candidate is self._candidate:
            self._count += 1
        else:
            self._candidate, self._count = candidate, 1
        if self._count >= self._cfg.confirm_frames or self.state in (
            FlightState.UNKNOWN,
            FlightState.STANDBY,
            FlightState.TAKING_OFF,
            FlightState.LANDING,
        ):
            return self._set(candidate)
        return self.state

    def _enter(self, phase: Phase, state: FlightState) -> FlightState:
        self.phase = phase
        return self._set(state)

    def _set(self, state: FlightState) -> FlightState:
        self.state = state
        self._candidate, self._count = None, 0
        return state
