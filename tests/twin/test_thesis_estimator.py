"""The thesis's estimator (equations 6.1-6.6), one behaviour per equation."""

import math

import pytest

from common.models import FlightState
from services.twin.estimator import ThesisEstimator
from tests.twin.frames import frame

FORWARD = FlightState.MOVING_FORWARDS
ONE_M_S2 = 1000.0 / 9.80665  # agx/agy of 1 m/s^2, in 0.001 g


def fly(est: ThesisEstimator, times: list[float], state: FlightState = FORWARD, **fields: float):
    out = (est.x, est.y)
    for k, t in enumerate(times):
        out = est.update(frame(t, k, **fields), state)  # type: ignore[arg-type]
    return out


def step(times: tuple[float, float] = (0.0, 0.1), **fields: float) -> tuple[float, float]:
    """Where one frame after a first one moves a fresh estimator."""
    return fly(ThesisEstimator(), list(times), **fields)


def test_each_frame_moves_a_tenth_of_its_speed_along_the_velocity():
    x, y = step(vgx=5)
    assert (x, y) == (pytest.approx(0.05), pytest.approx(0.0))


def test_the_acceleration_term_adds_a_times_t_diff_to_the_speed():
    # 6.1-6.3: v = 1 m/s^2 * 0.1 s + 0.5 m/s = 0.6 m/s, so the step is 0.06 m, not 0.05.
    assert step(vgx=5, agx=ONE_M_S2)[0] == pytest.approx(0.06)
    assert step((0.0, 0.3), vgx=5, agx=ONE_M_S2)[0] == pytest.approx(0.08)


def test_the_time_between_frames_enters_only_the_acceleration_term():
    # 6.5-6.6 take no time: a frame 0.3 s after the last moves as far as one 0.1 s after.
    assert step((0.0, 0.3), vgx=5)[0] == pytest.approx(step((0.0, 0.1), vgx=5)[0])


def test_the_direction_is_the_angle_of_the_velocity_vector_plus_the_bearing():
    # 6.4: forward and right at once is 45 deg clockwise from the nose (right is world -y).
    x, y = step(vgx=3, vgy=3)
    assert math.degrees(math.atan2(-y, x)) == pytest.approx(45.0)
    # Tello yaw 90 (turned clockwise): forward is world -y.
    x, y = step(vgx=5, yaw=90)
    assert (x, y) == (pytest.approx(0.0, abs=1e-12), pytest.approx(-0.05))


def test_a_start_heading_turns_the_bearing():
    x, y = fly(ThesisEstimator(start_yaw=90.0), [0.0, 0.1], vgx=5)
    assert (x, y) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.05))


def test_the_distance_is_manhattan():
    # 6.5: 0.3 m/s forward and 0.4 m/s right is 0.5 m/s, but d = 0.3 + 0.4 = 0.7.
    x, y = step(vgx=3, vgy=4)
    assert math.hypot(x, y) == pytest.approx(0.07)


def test_the_scale_divides_the_distance():
    # 6.6 with a scale of our choosing: 0.5 m/s at scale 0.2 is 0.1 m.
    assert fly(ThesisEstimator(scale=0.2), [0.0, 0.1], vgx=5)[0] == pytest.approx(0.1)


def test_moves_at_or_under_the_minimum_distance_are_dropped():
    cm = ThesisEstimator(velocity_unit="cm/s")
    assert fly(cm, [0.0, 0.1, 0.2], vgx=4)[0] == 0.0  # 0.04 m/s: 4 mm a frame, under the 5 mm gate
    assert fly(cm, [0.3], vgx=6)[0] == pytest.approx(0.006)


def test_it_updates_only_while_moving():
    est = ThesisEstimator()
    for k, state in enumerate((FlightState.HOVERING, FlightState.TAKING_OFF, FlightState.LANDING)):
        assert fly(est, [k / 10], state, vgx=5) == (0.0, 0.0)
    assert fly(est, [0.3], FlightState.MOVING_LEFT, vgx=5)[0] == pytest.approx(0.05)


def test_a_frame_with_the_time_of_the_last_is_not_a_new_state_and_moves_nothing():
    x, _ = fly(ThesisEstimator(), [0.0, 0.1, 0.1], vgx=5)
    assert x == pytest.approx(0.05)
