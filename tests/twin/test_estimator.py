import math

import pytest

from services.twin.config import TwinConfig
from services.twin.estimator import PoseEstimator
from tests.twin.frames import frame


def run(est: PoseEstimator, times: list[float], airborne: bool = True, **fields: object):
    out = None
    for k, t in enumerate(times):
        out = est.update(frame(t, k, **fields), airborne)  # type: ignore[arg-type]
    assert out is not None
    return out


def ticks(seconds: float, hz: float = 10.0) -> list[float]:
    return [k / hz for k in range(int(seconds * hz) + 1)]


def test_forward_from_the_default_start_goes_along_plus_x():
    e = run(PoseEstimator(TwinConfig()), ticks(2.0), vgx=5, h=80, tof=90)
    assert e.x == pytest.approx(1.0, abs=1e-6)
    assert e.y == pytest.approx(0.0, abs=1e-9)
    assert e.vx == pytest.approx(0.5)


def test_right_in_the_sdk_is_minus_y_in_the_world():
    e = run(PoseEstimator(TwinConfig()), ticks(1.0), vgy=5, h=80, tof=90)
    assert e.y == pytest.approx(-0.5, abs=1e-6)
    assert e.v_left == pytest.approx(-0.5)


def test_clockwise_tello_yaw_is_negative_world_yaw_and_rotates_forward_motion():
    # Tello yaw 90 = turned 90 deg clockwise: the nose points along world -y.
    e = run(PoseEstimator(TwinConfig()), ticks(1.0), yaw=90, vgx=5, h=80, tof=90)
    assert e.yaw == pytest.approx(-90.0)
    assert e.x == pytest.approx(0.0, abs=1e-6)
    assert e.y == pytest.approx(-0.5, abs=1e-6)


def test_start_pose_from_config_offsets_position_and_heading():
    cfg = TwinConfig(x=1.0, y=2.0, z=0.0, yaw=90.0)
    e = run(PoseEstimator(cfg), ticks(1.0), vgx=5, h=80, tof=90)
    assert e.yaw == pytest.approx(90.0)
    assert (e.x, e.y) == (pytest.approx(1.0, abs=1e-6), pytest.approx(2.5, abs=1e-6))


def test_integration_uses_the_true_time_between_frames_not_100_ms():
    times = [0.0, 0.05, 0.2, 0.27, 0.45, 0.5, 0.71, 0.8, 1.03, 1.1]
    e = run(PoseEstimator(TwinConfig()), times, vgx=5, h=80, tof=90)
    assert e.x == pytest.approx(0.5 * 1.1, abs=1e-6)


def test_a_frame_out_of_order_or_at_the_same_time_integrates_nothing():
    est = PoseEstimator(TwinConfig())
    run(est, [0.0, 0.1, 0.2], vgx=5, h=80, tof=90)
    x = est.update(frame(0.2, 3, vgx=5, h=80, tof=90), True).x
    x_back = est.update(frame(0.15, 4, vgx=5, h=80, tof=90), True).x
    assert x == pytest.approx(0.1, abs=1e-6)
    assert x_back == pytest.approx(x)
    assert est.update(frame(0.3, 5, vgx=5, h=80, tof=90), True).x == pytest.approx(0.15, abs=1e-6)


def test_a_long_gap_is_integrated_only_up_to_max_gap_and_widens_the_uncertainty():
    est = PoseEstimator(TwinConfig(max_gap_s=1.0))
    before = run(est, [0.0, 0.1], vgx=5, h=80, tof=90)
    after = est.update(frame(5.1, 2, vgx=5, h=80, tof=90), True)
    assert after.x - before.x == pytest.approx(0.5, abs=1e-6)
    assert after.sigma_xy - before.sigma_xy > 1.0


def test_distance_is_euclidean_for_diagonal_motion():
    # 0.3 m/s forward and 0.4 m/s right: 0.5 m/s along the diagonal (the thesis's |vx|+|vy| says 0.7).
    e = run(PoseEstimator(TwinConfig()), ticks(2.0), vgx=3, vgy=4, h=0, tof=10)
    assert e.distance == pytest.approx(1.0, rel=0.01)
    assert math.hypot(e.x, e.y) == pytest.approx(1.0, abs=1e-6)


def test_cm_per_s_unit_from_config():
    e = run(PoseEstimator(TwinConfig(velocity_unit="cm/s")), ticks(1.0), vgx=50, h=80, tof=90)
    assert e.x == pytest.approx(0.5, abs=1e-6)


def test_world_frame_velocities_are_not_rotated_by_the_current_yaw():
    e = run(PoseEstimator(TwinConfig(velocity_frame="world")), ticks(1.0), yaw=90, vgx=5, h=80, tof=90)
    assert (e.x, e.y) == (pytest.approx(0.5, abs=1e-6), pytest.approx(0.0, abs=1e-6))
    assert e.v_left == pytest.approx(0.5)  # moving along world +x while facing -y: to the drone's left


def test_height_follows_h_and_tof_and_ignores_out_of_range_tof():
    est = PoseEstimator(TwinConfig())
    run(est, ticks(1.0), airborne=False, h=0, tof=10)
    e = run(est, [1.1 + k / 10 for k in range(20)], h=80, tof=90, baro=100.8)
    assert e.z == pytest.approx(0.8, abs=0.01)
    e = run(est, [3.2 + k / 10 for k in range(20)], h=150, tof=6553, baro=101.5)
    assert e.z == pytest.approx(1.5, abs=0.01)


def test_a_twin_started_in_flight_takes_its_height_from_the_first_frame():
    e = PoseEstimator(TwinConfig()).update(frame(0.0, h=120, tof=130, baro=101.2), True)
    assert e.z == pytest.approx(1.2, abs=0.01)


def test_on_the_ground_tof_is_not_height_and_the_baro_bias_is_learnt():
    est = PoseEstimator(TwinConfig())
    e = run(est, ticks(2.0), airborne=False, h=0, tof=10, baro=182.36)
    assert e.z == pytest.approx(0.0, abs=0.005)
    assert e.baro_bias == pytest.approx(182.36, abs=0.05)


def test_vertical_velocity_is_up_positive_when_vgz_is_down_positive():
    e = run(PoseEstimator(TwinConfig()), ticks(1.0), vgz=-5, h=80, tof=90)
    assert e.vz_reading == pytest.approx(0.5)
    assert e.vz > 0.0


def test_uncertainty_grows_with_flying_and_not_while_still():
    est = PoseEstimator(TwinConfig())
    still = run(est, ticks(2.0), h=80, tof=90)
    moving = run(est, [2.1 + k / 10 for k in range(30)], vgx=5, h=80, tof=90)
    farther = run(est, [5.1 + k / 10 for k in range(30)], vgx=5, h=80, tof=90)
    assert still.sigma_xy == 0.0
    assert 0.01 < moving.sigma_xy < farther.sigma_xy


def test_standing_on_the_ground_readings_do_not_move_the_drone():
    e = run(PoseEstimator(TwinConfig()), ticks(2.0), airborne=False, vgx=1, vgy=-1, h=0, tof=10)
    assert (e.x, e.y, e.sigma_xy) == (0.0, 0.0, 0.0)
