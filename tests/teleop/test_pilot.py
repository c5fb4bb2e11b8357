"""The keyboard pilot, tick by tick with a fake clock."""

from __future__ import annotations

from dataclasses import dataclass

from services.teleop.keymap import Action
from services.teleop.pilot import KeyPilot, Mode, PilotSettings


@dataclass
class FakeClock:
    now: float = 1000.0

    def __call__(self) -> float:
        return self.now

    def advance(self, dt: float) -> None:
        self.now += dt


def texts(out) -> list[str]:
    return [c.sdk_text() for c in out.commands]


def run(
    pilot: KeyPilot,
    clock: FakeClock,
    seconds: float,
    dt: float = 0.01,
    repeat_every: float | None = None,
    key: Action | None = None,
) -> list[str]:
    """Tick for `seconds`; with `repeat_every`, press `key` as a terminal's auto-repeat would."""
    sent: list[str] = []
    steps = round(seconds / dt)
    next_repeat = repeat_every
    elapsed = 0.0
    for _ in range(steps):
        clock.advance(dt)
        elapsed += dt
        if repeat_every is not None and key is not None and elapsed >= next_repeat - 1e-9:
            sent += texts(pilot.press(key))
            next_repeat += repeat_every
        sent += texts(pilot.tick())
    return sent


def make(**kw) -> tuple[KeyPilot, FakeClock]:
    clock = FakeClock()
    return KeyPilot(PilotSettings(**kw), clock), clock


def test_a_held_key_sends_rc_at_a_steady_rate_then_one_zero_rc_after_silence():
    pilot, clock = make(stick_rate_hz=10, hold_first_s=0.5, hold_repeat_s=0.25, speed=50)
    first = texts(pilot.press(Action.FORWARD))
    assert first == ["rc 0 50 0 0"]
    # auto-repeat starts after 0.4 s, then every 30 ms, for 2 s in all
    held = run(pilot, clock, 0.4) + run(pilot, clock, 1.6, repeat_every=0.03, key=Action.FORWARD)
    assert set(held) == {"rc 0 50 0 0"}
    assert 18 <= len(held) <= 21  # 10 Hz over 2 s, with the first rc sent on the press
    soon = run(pilot, clock, 0.27)  # the repeats stop: released once hold_repeat_s has passed
    assert soon[-1] == "rc 0 0 0 0"
    assert set(soon[:-1]) <= {"rc 0 50 0 0"} and len(soon) <= 4
    assert run(pilot, clock, 1.0) == []
    assert pilot.sticks() == (0, 0, 0, 0)


def test_a_single_tap_holds_for_the_terminal_repeat_delay_only():
    pilot, clock = make(stick_rate_hz=10, hold_first_s=0.5, hold_repeat_s=0.25)
    pilot.press(Action.CW)
    sent = run(pilot, clock, 2.0)
    assert sent[-1] == "rc 0 0 0 0"
    assert sent.count("rc 0 0 0 0") == 1
    assert 4 <= len([s for s in sent if s == "rc 0 0 0 50"]) <= 6


def test_keys_on_different_channels_combine_and_the_opposite_key_takes_over():
    pilot, clock = make(speed=40)
    assert texts(pilot.press(Action.FORWARD)) == ["rc 0 40 0 0"]
    assert texts(pilot.press(Action.LEFT)) == ["rc -40 40 0 0"]
    assert texts(pilot.press(Action.BACK)) == ["rc -40 -40 0 0"]
    assert texts(pilot.press(Action.UP)) == ["rc -40 -40 40 0"]
    assert texts(pilot.press(Action.CCW)) == ["rc -40 -40 40 -40"]


def test_space_stops_at_once_and_nothing_follows():
    pilot, clock = make()
    pilot.press(Action.FORWARD)
    assert texts(pilot.press(Action.STOP)) == ["rc 0 0 0 0", "stop"]
    assert run(pilot, clock, 1.0) == []


def test_land_drops_the_sticks_without_an_rc_after_it():
    pilot, clock = make()
    pilot.press(Action.RIGHT)
    assert texts(pilot.press(Action.LAND)) == ["land"]
    assert run(pilot, clock, 1.0) == []


def test_step_mode_sends_one_move_per_press_despite_auto_repeat():
    pilot, clock = make(step_mode=True, step_cm=30, step_deg=90)
    assert pilot.mode is Mode.STEP
    assert texts(pilot.press(Action.FORWARD)) == ["speed 50", "forward 30"]  # moves fly at the speed shown
    assert run(pilot, clock, 1.0, repeat_every=0.03, key=Action.FORWARD) == []
    clock.advance(1.0)
    assert texts(pilot.press(Action.FORWARD)) == ["forward 30"]
    assert texts(pilot.press(Action.CW)) == ["cw 90"]
    assert texts(pilot.press(Action.DOWN)) == ["down 30"]


def test_speed_keys_change_stick_deflection_and_step_speed_within_limits():
    pilot, clock = make(speed=90, speed_increment=10)
    assert texts(pilot.press(Action.SPEED_UP)) == []
    assert pilot.speed == 100
    assert pilot.press(Action.SPEED_UP).notice == "speed 100 (limit)"
    assert texts(pilot.press(Action.FORWARD)) == ["rc 0 100 0 0"]
    clock.advance(0.01)
    pilot.press(Action.SPEED_DOWN)
    assert texts(pilot.tick()) == ["rc 0 90 0 0"]
    assert texts(pilot.press(Action.TOGGLE_MODE)) == ["rc 0 0 0 0", "speed 90"]
    assert texts(pilot.press(Action.SPEED_DOWN)) == ["speed 80"]
    for _ in range(20):
        pilot.press(Action.SPEED_DOWN)
    assert pilot.speed == 10


def test_emergency_needs_a_second_press_within_the_window():
    pilot, clock = make(emergency_window_s=1.0)
    out = pilot.press(Action.EMERGENCY)
    assert out.commands == () and "again" in (out.notice or "")
    clock.advance(1.5)
    assert texts(pilot.press(Action.EMERGENCY)) == []  # too late: this press arms again
    clock.advance(0.5)
    assert texts(pilot.press(Action.EMERGENCY)) == ["emergency"]
    clock.advance(0.2)
    assert texts(pilot.press(Action.EMERGENCY)) == []  # confirmation is consumed


def test_another_key_between_the_two_presses_cancels_the_emergency():
    pilot, clock = make()
    pilot.press(Action.EMERGENCY)
    pilot.press(Action.BATTERY)
    assert texts(pilot.press(Action.EMERGENCY)) == []


def test_emergency_without_confirmation_when_configured():
    pilot, _ = make(emergency_confirm=False)
    assert texts(pilot.press(Action.EMERGENCY)) == ["emergency"]


def test_commands_carry_the_teleop_source():
    pilot, _ = make()
    for action in (Action.TAKEOFF, Action.FORWARD, Action.BATTERY, Action.LAND):
        assert all(c.source == "teleop" for c in pilot.press(action).commands)
