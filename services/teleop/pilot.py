"""The keyboard pilot: key presses in, SDK commands out. Pure: the clock is injected.

Stick mode: a held motion key deflects one rc channel; while any key is held
the pilot repeats `rc a b c d` at a steady rate, and once every key has
fallen silent it sends one zero `rc`. Terminals report no key-up, so a key
counts as held while its auto-repeat keeps arriving: until `hold_first_s`
after the first press (the terminal's repeat delay), then `hold_repeat_s`
after each repeat.

Step mode: a motion key is one discrete move (`forward 50`, `cw 45`); the
auto-repeat of a held key does not queue more moves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from pydantic import Field

from common import sdk
from common.config import Section
from common.models import Command
from services.teleop.keymap import MOTIONS, Action

SOURCE = "teleop"
ZERO = (0, 0, 0, 0)


# rc channels: a left/right (right +), b forward/back (forward +), c up/down (up +), d yaw (cw +).
def _rc_channel(command: str) -> tuple[int, int]:
    """The stick channel and sign of a motion command, from the SDK table's direction and turn."""
    spec = sdk.COMMANDS[command]
    if spec.turn:
        return 3, -spec.turn
    assert spec.direction is not None
    forward, left, up = spec.direction
    sticks = (-left, forward, up)
    channel = next(k for k, v in enumerate(sticks) if v)
    return channel, round(sticks[channel])


# Each motion key is the SDK command of its name: a step of it, or a deflection of its stick.
STEP_COMMAND: dict[Action, str] = {a: a.value for a in MOTIONS}
RC_CHANNEL: dict[Action, tuple[int, int]] = {a: _rc_channel(a.value) for a in MOTIONS}
PILOT_ACTIONS = MOTIONS | {
    Action.STOP,
    Action.TAKEOFF,
    Action.LAND,
    Action.EMERGENCY,
    Action.BATTERY,
    Action.SPEED_UP,
    Action.SPEED_DOWN,
    Action.TOGGLE_MODE,
}


class Mode(str, Enum):
    STICK = "stick"
    STEP = "step"


class PilotSettings(Section):
    """The pilot's feel; TeleopConfig is these fields and the cockpit's own. Units: s, Hz, cm, deg, cm/s."""

    stick_rate_hz: float = Field(15.0, gt=0.0, le=50.0)  # rc commands per second while a key is held
    # Terminals send no key-up: a key counts as held until its auto-repeat falls silent this long.
    # The first repeat comes only after the terminal's repeat delay (0.25-0.66 s: X11 defaults to 660 ms), hence two values.
    hold_first_s: float = Field(0.7, gt=0.0, le=2.0)
    hold_repeat_s: float = Field(0.3, gt=0.0, le=2.0)
    speed: int = Field(50, ge=10, le=100)  # stick deflection (rc units) and step-mode speed (cm/s)
    speed_increment: int = Field(10, ge=1, le=50)
    step_cm: int = Field(50, ge=20, le=500)
    step_deg: int = Field(45, ge=1, le=360)
    step_mode: bool = False
    emergency_confirm: bool = True
    emergency_window_s: float = Field(1.0, gt=0.0, le=5.0)


@dataclass(frozen=True)
class Output:
    """What one key press or tick produced: commands to send (in order) and a line for the pilot."""

    commands: tuple[Command, ...] = ()
    notice: str | None = None


@dataclass
class _Hold:
    last: float
    repeated: bool


def _cmd(name: str, *args: int) -> Command:
    return Command(cmd=name, args=args, source=SOURCE)


class KeyPilot:
    """One drone's pilot: which keys are held, the mode, the speed, the emergency confirmation."""

    def __init__(self, settings: PilotSettings, clock: Callable[[], float]):
        self.settings = settings
        self._clock = clock
        self.mode = Mode.STEP if settings.step_mode else Mode.STICK
        self.speed = settings.speed
        self._held: dict[Action, _Hold] = {}
        self._sent = ZERO  # sticks of the last rc sent
        self._last_rc_at: float | None = None
        self._emergency_armed_at: float | None = None
        self._speed_sent: int | None = None  # last `speed` sent: step moves fly at the speed shown

    # ---- reading ---------------------------------------------------------

    def sticks(self) -> tuple[int, int, int, int]:
        """Current stick deflection, from the keys held now (step mode: always zero)."""
        if self.mode is Mode.STEP:
            return ZERO
        values = [0, 0, 0, 0]
        for action in self._held:
            channel, sign = RC_CHANNEL[action]
            values[channel] = sign * self.speed
        return (values[0], values[1], values[2], values[3])

    def held(self) -> tuple[Action, ...]:
        return tuple(self._held)

    @property
    def emergency_armed(self) -> bool:
        return (
            self._emergency_armed_at is not None
            and self._clock() - self._emergency_armed_at <= self.settings.emergency_window_s
        )

    # ---- input -----------------------------------------------------------

    def press(self, action: Action) -> Output:
        """A key press (or an auto-repeat of a held key)."""
        now = self._clock()
        self._expire(now)
        if action in MOTIONS:
            return self._motion(action, now)
        if action is not Action.EMERGENCY:
            self._emergency_armed_at = None
        if action is Action.STOP:
            return Output(self._release(send_zero=True) + (_cmd("stop"),), "stop: hover")
        if action is Action.TAKEOFF:
            return Output((_cmd("takeoff"),), "take off")
        if action is Action.LAND:
            return Output(self._release(send_zero=False) + (_cmd("land"),), "land")
        if action is Action.EMERGENCY:
            return self._emergency(now)
        if action is Action.BATTERY:
            return Output((_cmd("battery?"),))
        if action in (Action.SPEED_UP, Action.SPEED_DOWN):
            return self._change_speed(action)
        if action is Action.TOGGLE_MODE:
            return self._toggle_mode()
        return Output()

    def tick(self) -> Output:
        """Called often (at least at the stick rate): repeats rc while held, zero rc once released."""
        now = self._clock()
        self._expire(now)
        if self.mode is Mode.STEP:
            return Output()
        sticks = self.sticks()
        if sticks == ZERO:
            if self._sent != ZERO:
                return Output((self._rc(ZERO, now),))
            return Output()
        due = self._last_rc_at is None or now - self._last_rc_at >= 1.0 / self.settings.stick_rate_hz - 1e-9
        if due or sticks != self._sent:
            return Output((self._rc(sticks, now),))
        return Output()

    def release_all(self) -> Output:
        """Let go of every key now (switching drones, quitting): a zero rc if the sticks were deflected."""
        return Output(self._release(send_zero=True))

    # ---- internals -------------------------------------------------------

    def _motion(self, action: Action, now: float) -> Output:
        hold = self._held.get(action)
        if hold is not None:
            hold.last = now
            hold.repeated = True
            if self.mode is Mode.STEP:
                return Output()  # auto-repeat of a step key: one move per press
            return self.tick()
        channel, _ = RC_CHANNEL[action]
        for other in [a for a in self._held if RC_CHANNEL[a][0] == channel]:
            del self._held[other]  # the opposite key takes the channel over at once
        self._held[action] = _Hold(now, False)
        if self.mode is Mode.STEP:
            size = self.settings.step_deg if action in (Action.CW, Action.CCW) else self.settings.step_cm
            return Output(self._speed_command() + (_cmd(STEP_COMMAND[action], size),))
        return Output((self._rc(self.sticks(), now),))

    def _expire(self, now: float) -> None:
        s = self.settings
        for action, hold in list(self._held.items()):
            limit = s.hold_repeat_s if hold.repeated else s.hold_first_s
            if now - hold.last > limit:
                del self._held[action]

    def _rc(self, sticks: tuple[int, int, int, int], now: float) -> Command:
        self._sent = sticks
        self._last_rc_at = now
        return _cmd("rc", *sticks)

    def _release(self, send_zero: bool) -> tuple[Command, ...]:
        self._held.clear()
        if self._sent == ZERO:
            return ()
        if not send_zero:
            self._sent = ZERO
            return ()
        return (self._rc(ZERO, self._clock()),)

    def _speed_command(self) -> tuple[Command, ...]:
        if self._speed_sent == self.speed:
            return ()
        self._speed_sent = self.speed
        return (_cmd("speed", self.speed),)

    def _emergency(self, now: float) -> Output:
        s = self.settings
        if not s.emergency_confirm or self.emergency_armed:
            self._emergency_armed_at = None
            self._release(send_zero=False)
            return Output((_cmd("emergency"),), "EMERGENCY: motors off")
        self._emergency_armed_at = now
        return Output(
            (), f"EMERGENCY armed: press again within {s.emergency_window_s:g} s to stop the motors"
        )

    def _change_speed(self, action: Action) -> Output:
        step = self.settings.speed_increment if action is Action.SPEED_UP else -self.settings.speed_increment
        new = max(10, min(100, self.speed + step))
        if new == self.speed:
            return Output((), f"speed {self.speed} (limit)")
        self.speed = new
        if self.mode is Mode.STEP:
            return Output(self._speed_command(), f"speed {new} cm/s")
        return Output((), f"stick speed {new}")

    def _toggle_mode(self) -> Output:
        if self.mode is Mode.STICK:
            zero = self._release(send_zero=True)
            self.mode = Mode.STEP
            self._speed_sent = None
            return Output(
                zero + self._speed_command(),
                f"step mode: {self.settings.step_cm} cm / {self.settings.step_deg} deg per press",
            )
        self._held.clear()
        self.mode = Mode.STICK
        return Output((), "stick mode: hold keys to fly")
