"""The repeat logic, against a fake drone that flies each command at once (no Zenoh, no sleeps)."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.rrn.repeat import Outcome, Repeater, Settings, body_offset_cm, go_commands, hold_sticks, refusal
from services.rrn.route import Pose4, Route
from tests.rrn.helpers import FakeDrone, fix, write_route


def run(repeater: Repeater, drone: FakeDrone, until: float = 120.0) -> float:
    now = 0.0
    pending = repeater.start(now, fix(now, *vars_of(drone.pose)))
    while repeater.state == "repeating" and now < until:
        for c in pending:
            drone.fly(c)
        answers = [c for c in pending if c.answered and c.cmd != "stop"]
        pending = []
        now += 0.05
        for c in answers:
            pending += repeater.on_outcome(now, Outcome(c.token, "answered", "ok"))
        if not pending:
            pending = repeater.tick(now, fix(now, *vars_of(drone.pose)))
    for c in pending:
        drone.fly(c)
    return now


def vars_of(p: Pose4) -> tuple[float, float, float, float]:
    return p.x, p.y, p.z, p.yaw


@pytest.fixture
def route(tmp_path: Path) -> Route:
    return write_route(tmp_path / "l.csv")


def test_open_loop_without_drift_replays_the_recorded_commands_and_completes(route: Route):
    drone = FakeDrone()
    rep = Repeater(route, "open", Settings(), "t")
    run(rep, drone)
    assert rep.state == "done"
    assert drone.flown == ["takeoff", "forward 50", "cw 90", "forward 50"]
    assert all(d is not None and d < 0.01 for d in rep.deviations)
    assert rep.final_deviation is not None and rep.final_deviation < 0.01


def test_open_loop_keeps_the_recorded_time_gaps(route: Route):
    rep = Repeater(route, "open", Settings(settle_s=0.0), "t")
    sent_at: list[float] = []
    now = 0.0
    drone = FakeDrone()
    pending = rep.start(now, fix(now, *vars_of(drone.pose)))
    while rep.state == "repeating" and now < 60:
        for c in pending:
            sent_at.append(now)
            drone.fly(c)
            pending = rep.on_outcome(now, Outcome(c.token, "answered", "ok"))
        now += 0.01
        pending += rep.tick(now, fix(now, *vars_of(drone.pose)))
    gaps = [b - a for a, b in zip(sent_at, sent_at[1:])]
    assert gaps == pytest.approx([5.0, 3.0, 3.0], abs=0.02)


def test_open_loop_aborts_on_deviation_with_stop_and_reports_step_and_deviation(route: Route):
    drone = FakeDrone(push=(0.0, 0.2))  # 0.2 m to the left per command
    rep = Repeater(route, "open", Settings(validation_radius=0.3), "t")
    run(rep, drone)
    assert rep.state == "aborted"
    assert drone.flown == ["takeoff", "forward 50", "stop"]  # nothing flown after the check failed
    assert rep.step == 2
    assert rep.deviation == pytest.approx(0.4, abs=0.01)
    assert "step 2" in (rep.reason or "") and "0.40 m" in (rep.reason or "")
    assert rep.sent[-1].cmd == "stop" and rep.sent[-1].source == "rrn"


def test_closed_loop_with_drift_completes_within_the_radius_using_go_within_sdk_ranges(route: Route):
    drone = FakeDrone(push=(0.0, 0.2))
    rep = Repeater(route, "closed", Settings(validation_radius=0.3), "t")
    run(rep, drone)
    assert rep.state == "done", rep.reason
    gos = [c for c in rep.sent if c.cmd == "go"]
    assert gos, "closed loop flies go commands"
    for g in gos:
        x, y, z, speed = (int(a) for a in g.args)
        assert all(-500 <= v <= 500 for v in (x, y, z)) and 10 <= speed <= 100
        assert not all(-20 <= v <= 20 for v in (x, y, z))
    assert all(d is not None and d <= 0.3 for d in rep.deviations)
    assert rep.final_deviation is not None and rep.final_deviation <= 0.21


def test_closed_loop_turns_to_the_recorded_yaw_not_by_the_recorded_angle(tmp_path: Path):
    rows = [(0.0, "cw 90", Pose4(0, 0, 0.8, 0.0))]
    route = write_route(tmp_path / "r.csv", rows=rows, end=Pose4(0, 0, 0.8, -90.0), start_state="air")
    drone = FakeDrone(pose=Pose4(0, 0, 0.8, -10.0))
    rep = Repeater(route, "closed", Settings(), "t")
    run(rep, drone)
    assert drone.flown == ["cw 80"]


def test_closed_loop_steers_back_before_a_rotation(tmp_path: Path):
    rows = [(0.0, "cw 90", Pose4(0, 0, 0.8, 0.0))]
    route = write_route(tmp_path / "r.csv", rows=rows, end=Pose4(0, 0, 0.8, -90.0), start_state="air")
    drone = FakeDrone(pose=Pose4(0.25, 0.0, 0.8, 0.0))
    rep = Repeater(route, "closed", Settings(), "t")
    run(rep, drone)
    assert drone.flown == ["go -25 0 0 60", "cw 90"]


def test_go_is_in_the_body_frame():
    # facing -90 (right of the start heading): a target at world -y is straight ahead
    assert body_offset_cm(Pose4(0, 0, 1, -90.0), Pose4(0, -0.5, 1, -90.0)) == (50, 0, 0)
    # facing +90: world +x is to the drone's right (negative y in the body frame)
    assert body_offset_cm(Pose4(0, 0, 1, 90.0), Pose4(0.3, 0, 1.2, 90.0)) == (0, -30, 20)


def test_go_skips_offsets_under_20_cm_and_splits_long_ones():
    here = Pose4(0, 0, 1, 0)
    assert go_commands(here, Pose4(0.15, -0.19, 1.1, 0), 50) == []
    legs = go_commands(here, Pose4(7.0, 0.3, 1.0, 0), 50)
    assert [c.args for c in legs] == [(350, 15, 0, 50), (350, 15, 0, 50)]


def test_a_pilot_command_aborts_the_repeat_without_sending_anything(route: Route):
    rep = Repeater(route, "closed", Settings(), "t")
    first = rep.start(0.0, fix(0.0, 0, 0, 0))
    assert [c.cmd for c in first] == ["takeoff"]
    assert rep.pilot(0.5, "forward 20") == []
    assert rep.state == "aborted" and "pilot" in (rep.reason or "")
    assert rep.on_outcome(1.0, Outcome(first[0].token, "answered", "ok")) == []
    assert rep.tick(2.0, fix(2.0, 0, 0, 0.8)) == []


def test_an_error_answer_aborts_the_repeat(route: Route):
    rep = Repeater(route, "open", Settings(), "t")
    first = rep.start(0.0, fix(0.0, 0, 0, 0))
    rep.on_outcome(1.0, Outcome(first[0].token, "answered", "error Motor stop"))
    assert rep.state == "aborted" and "error Motor stop" in (rep.reason or "")


def test_a_failed_move_aborts_the_repeat_with_stop_so_the_drone_hovers(route: Route):
    rep = Repeater(route, "open", Settings(settle_s=0.0), "t")
    first = rep.start(0.0, fix(0.0, 0, 0, 0))
    rep.on_outcome(1.0, Outcome(first[0].token, "answered", "ok"))
    move = rep.tick(6.0, fix(6.0, 0, 0, 0.8))
    assert [c.sdk_text() for c in move] == ["forward 50"]
    reason = "no answer within 9.0 s; not repeated, outcome unknown (link up)"
    out = rep.on_outcome(15.0, Outcome(move[0].token, "failed", reason))
    assert [c.cmd for c in out] == ["stop"] and out[0].token not in (None, move[0].token)
    assert rep.state == "aborted" and "outcome unknown" in (rep.reason or "")
    assert rep.tick(16.0, fix(16.0, 0.5, 0, 0.8)) == []


def test_no_answer_in_time_aborts_with_stop(route: Route):
    rep = Repeater(route, "open", Settings(outcome_timeout_s=5.0), "t")
    rep.start(0.0, fix(0.0, 0, 0, 0))
    assert rep.tick(4.0, fix(4.0, 0, 0, 0.8)) == []
    out = rep.tick(5.5, fix(5.5, 0, 0, 0.8))
    assert [c.cmd for c in out] == ["stop"] and rep.state == "aborted"


def test_a_stale_twin_aborts_with_stop_before_the_next_step(route: Route):
    rep = Repeater(route, "open", Settings(), "t")
    first = rep.start(0.0, fix(0.0, 0, 0, 0))
    rep.on_outcome(1.0, Outcome(first[0].token, "answered", "ok"))
    out = rep.tick(6.0, fix(6.0, 0, 0, 0.8, stale=True))
    assert [c.cmd for c in out] == ["stop"] and "stale" in (rep.reason or "")


@pytest.mark.parametrize(
    "f, needle",
    [
        (None, "no pose"),
        (fix(0.0, 0, 0, 0, stale=True), "stale"),
        (fix(-5.0, 0, 0, 0), "stale"),
        (fix(0.0, 0, 0, 0.8), "starts on the ground"),
        (fix(0.0, 0.5, 0, 0), "0.50 m from the route's start"),
    ],
)
def test_a_repeat_is_refused_with_a_reason(route: Route, f, needle: str):
    reason = refusal(route, f, 0.0, Settings())
    assert reason is not None and needle in reason


def test_a_repeat_from_the_start_pose_is_not_refused(route: Route):
    assert refusal(route, fix(0.0, 0.1, 0, 0), 0.0, Settings()) is None


def test_the_stick_hold_pushes_towards_the_recorded_pose_within_stick_ranges():
    s = Settings(hold_gain=1.0, hold_max_speed=0.3)
    # facing the start heading, the target 10 cm to the left: left stick (a < 0), nothing else
    assert hold_sticks(Pose4(0, 0, 1, 0), Pose4(0, 0.1, 1, 0), s).args == (-10, 0, 0, 0)
    # facing -90, a target far ahead in world -y: forward stick, capped at 0.3 m/s
    assert hold_sticks(Pose4(0, 0, 1, -90), Pose4(0, -2.0, 1, -90), s).args == (0, 30, 0, 0)


def test_closed_loop_releases_the_sticks_before_the_next_command(route: Route):
    drone = FakeDrone(push=(0.0, 0.1))
    rep = Repeater(route, "closed", Settings(hold_timeout_s=1.0), "t")
    run(rep, drone)
    texts = [c.sdk_text() for c in rep.sent]
    for i, text in enumerate(texts):
        if text.startswith("rc ") and i + 1 < len(texts) and not texts[i + 1].startswith("rc "):
            assert text == "rc 0 0 0 0"


def test_the_stick_hold_reaches_the_pose_against_a_steady_drift_the_twin_sees(tmp_path: Path):
    # Hovering 10 cm off the recorded pose in a 5 cm/s drift: sticks proportional to the error alone
    # would stall drift / gain (4 cm) away; the hold's integral takes it within tolerance.
    route = write_route(
        tmp_path / "hold.csv",
        [(0.0, "takeoff", Pose4(0.0, 0.0, 0.0, 0.0)), (4.0, "stop", Pose4(0.0, 0.0, 0.8, 0.0))],
        end=Pose4(0.0, 0.0, 0.8, 0.0),
    )
    s = Settings(hold_tolerance=0.02, hold_timeout_s=10.0)
    rep = Repeater(route, "closed", s, "t")
    x, y, drift, sticks, now = 0.0, 0.1, 0.05, (0.0, 0.0), 0.0
    pending = rep.start(now, fix(now, x, y, 0.0))
    while rep.state == "repeating" and now < 30.0:
        answered = []
        for c in pending:
            if c.cmd == "rc":  # a: right, b: forward (the drone faces world +x)
                sticks = (int(c.args[1]) / 100 * s.rc_full_speed, -int(c.args[0]) / 100 * s.rc_full_speed)
            elif c.answered:
                answered += rep.on_outcome(now, Outcome(c.token, "answered", "ok"))
        now += 0.05
        x, y = x + sticks[0] * 0.05, y + (sticks[1] + drift) * 0.05
        pending = answered + rep.tick(now, fix(now, x, y, 0.8))
    assert rep.state == "done"
    assert rep.deviations[1] is not None and rep.deviations[1] < 0.025
