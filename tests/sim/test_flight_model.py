"""The motion model, driven tick by tick: where SDK commands take the drone (REP-103 world frame)."""

from __future__ import annotations

import pytest

from common.models import FlightState
from tests.sim.helpers import Clocked


def test_takeoff_climbs_to_about_80_cm_and_hovers():
    sim = Clocked()
    sim.send("command")
    sim.until_reply("takeoff")
    truth = sim.truth()
    assert truth.z == pytest.approx(0.8, abs=0.02)
    assert truth.flying and truth.flight_state is FlightState.HOVERING


def test_forward_50_ends_half_a_metre_ahead():
    sim = Clocked().airborne()
    sim.until_reply("forward 50")
    t = sim.truth()
    assert (t.x, t.y, t.z) == pytest.approx((0.5, 0.0, 0.8), abs=0.01)


def test_right_50_goes_to_negative_y():
    sim = Clocked().airborne()
    sim.until_reply("right 50")
    assert (sim.truth().x, sim.truth().y) == pytest.approx((0.0, -0.5), abs=0.01)


def test_up_50_raises_z_by_half_a_metre():
    sim = Clocked().airborne()
    sim.until_reply("up 50")
    assert sim.truth().z == pytest.approx(1.3, abs=0.01)


def test_cw_90_turns_yaw_to_minus_90_and_ccw_turns_back():
    sim = Clocked().airborne()
    elapsed = sim.until_reply("cw 90")
    assert sim.truth().yaw == pytest.approx(-90.0, abs=0.5)
    assert 0.9 < elapsed < 2.0  # about 60-100 deg/s
    sim.until_reply("ccw 360")
    assert sim.truth().yaw == pytest.approx(-90.0, abs=0.5)
    sim.until_reply("ccw 90")
    assert sim.truth().yaw == pytest.approx(0.0, abs=0.5)


def test_forward_after_cw_90_follows_the_new_heading():
    sim = Clocked().airborne()
    sim.until_reply("cw 90")
    sim.until_reply("forward 100")
    assert (sim.truth().x, sim.truth().y) == pytest.approx((0.0, -1.0), abs=0.01)


def test_speed_setting_is_honoured():
    fast = Clocked().airborne()
    slow = Clocked().airborne()
    assert slow.send("speed 20") == ["ok"]
    t_fast = fast.until_reply("forward 200")
    t_slow = slow.until_reply("forward 200")
    assert t_slow > 9.5 and t_fast < 3.5
    assert slow.truth().x == pytest.approx(2.0, abs=0.01)


def test_velocity_is_acceleration_limited():
    sim = Clocked().airborne()
    sim.send("forward 300")
    sim.run(0.1)
    assert 0.1 < sim.truth().vx < 0.3  # 2 m/s^2 for 0.1 s
    sim.run(1.0)
    assert sim.truth().vx == pytest.approx(1.0, abs=0.01)  # default speed 100 cm/s


def test_go_and_curve_end_at_their_points():
    sim = Clocked().airborne()
    sim.until_reply("go 50 -30 40 60")
    t = sim.truth()
    assert (t.x, t.y, t.z) == pytest.approx((0.5, -0.3, 1.2), abs=0.01)
    sim.until_reply("curve 50 50 0 100 0 0 40")
    t = sim.truth()
    assert (t.x, t.y, t.z) == pytest.approx((1.5, -0.3, 1.2), abs=0.01)


def test_rc_sticks_set_velocity_and_centred_sticks_hover():
    sim = Clocked().airborne()
    assert sim.send("rc 0 50 0 0") == []
    sim.run(1.0)
    t = sim.truth()
    assert t.vx == pytest.approx(0.5, abs=0.01) and t.flight_state is FlightState.MOVING_FORWARDS
    sim.send("rc 30 0 0 0")  # stick right
    sim.run(1.0)
    assert sim.truth().vy == pytest.approx(-0.3, abs=0.01)
    sim.send("rc 0 0 0 50")  # yaw clockwise
    sim.run(1.0)
    assert sim.truth().flight_state is FlightState.ROTATING_CW
    assert sim.truth().yaw < -30
    sim.send("rc 0 0 0 0")
    sim.run(1.0)
    t = sim.truth()
    assert (t.vx, t.vy, t.vz) == pytest.approx((0, 0, 0), abs=1e-6)
    assert t.flight_state is FlightState.HOVERING


def test_stop_interrupts_a_move_which_gets_no_reply_and_hovers():
    sim = Clocked().airborne()
    sim.send("forward 300")
    sim.run(1.0)
    assert sim.send("stop") == ["ok"]
    later = sim.run(3.0)
    assert later == []  # the interrupted move is never answered
    t = sim.truth()
    assert 0.4 < t.x < 1.5 and t.vx == pytest.approx(0.0, abs=1e-6) and t.flying


def test_emergency_stops_the_motors_and_the_drone_falls():
    sim = Clocked().airborne()
    assert sim.send("emergency") == ["ok"]
    sim.run(0.2)
    assert sim.truth().vz < -1.0 and not sim.truth().flying
    sim.run(1.0)
    t = sim.truth()
    assert t.z == 0.0 and not t.flying and t.flight_state is FlightState.STANDBY


def test_land_reaches_the_ground_and_stops_the_motors():
    sim = Clocked().airborne()
    sim.until_reply("land")
    t = sim.truth()
    assert t.z == 0.0 and not t.flying
    assert sim.send("forward 50") == ["error Motor stop"]


def test_wind_pushes_a_hovering_drone():
    sim = Clocked(drift=(0.1, -0.2)).airborne()
    start = sim.truth()
    sim.run(5.0)
    t = sim.truth()
    assert (t.x - start.x, t.y - start.y) == pytest.approx((0.5, -1.0), abs=0.01)
    assert (t.vx, t.vy) == pytest.approx((0.1, -0.2), abs=1e-6)


def test_wind_does_not_move_a_landed_drone():
    sim = Clocked(drift=(0.5, 0.5))
    sim.run(2.0)
    assert (sim.truth().x, sim.truth().y) == (0.0, 0.0)


def test_noise_and_slow_drift_are_reproducible_with_a_seed():
    def flight(seed: int) -> tuple[float, float, list[dict[str, float]]]:
        sim = Clocked(noise=True, seed=seed, slow_drift_mps=0.05).airborne()
        sim.run(5.0)
        return sim.truth().x, sim.truth().y, sim.world.states()

    a, b, c = flight(7), flight(7), flight(8)
    assert a == b
    assert a[:2] != c[:2]
    assert abs(a[0]) > 1e-4  # drift moved the hovering drone
