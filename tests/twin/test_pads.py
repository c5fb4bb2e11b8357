"""Mission-pad fixes in the twin: a fix pulls a drifted estimate back and keeps it there."""

from __future__ import annotations

import math
import random

import pytest

from common.models import StateFrame
from common.pads import Pad, PadLayout
from services.twin.config import TwinConfig
from services.twin.estimator import Estimate, PoseEstimator
from services.twin.twin import DroneTwin
from tests.twin.frames import T0, frame

LAYOUT = PadLayout(layout=(Pad(id="m1", x=0.0, y=0.0, yaw=0.0), Pad(id="m3", x=2.0, y=1.0, yaw=90.0)))


def over_pad(f: StateFrame, mid: int, x: int, y: int, yaw_cw: int = 0) -> StateFrame:
    return f.model_copy(update={"mid": mid, "pad_x": x, "pad_y": y, "pad_z": f.h, "mpry": (0, 0, yaw_cw)})


def fixes_over_m1(est: PoseEstimator, ks: range, x_cm: int, y_cm: int = 0) -> Estimate:
    """Frame k of `ks` hovering at 80 cm over m1, each with its fix (x_cm, y_cm) off the pad's centre; the
    last estimate."""
    for k in ks:
        e = est.update(over_pad(frame(k / 10, k, h=80, tof=90), 1, x_cm, y_cm), True)
    return e


def test_a_pad_fix_pulls_a_drifted_twin_back_and_drift_stops_growing_while_in_view():
    est = PoseEstimator(TwinConfig(), LAYOUT)
    k = 0
    # Hovering over m1 with a biased velocity reading (0.1 m/s to the right) and no fix: it drifts.
    for k in range(100):
        e = est.update(frame(k / 10, k, vgy=1, h=80, tof=90), True)
    assert e.y == pytest.approx(-1.0, abs=0.02) and e.fix_t is None
    # Detection on: the pad says the drone is at its centre.
    errors = []
    for k in range(100, 300):
        e = est.update(over_pad(frame(k / 10, k, vgy=1, h=80, tof=90), 1, 0, 0), True)
        errors.append(math.hypot(e.x, e.y))
    assert errors[4] < 0.03  # pulled back within half a second of fixes
    assert max(errors[10:]) < 0.03  # and held while the pad is in view, though the reading still drifts
    assert e.fix_t == pytest.approx(T0 + 29.9)


def test_a_fix_over_a_turned_pad_places_the_drone_in_the_world_and_corrects_its_heading():
    est = PoseEstimator(TwinConfig(), LAYOUT)
    for k in range(60):
        # m3's rocket points along world y; 20 cm along it and 10 cm to its left is world (1.9, 1.2).
        # The drone's own yaw says 0, the pad says it heads 15 deg counter-clockwise of world y.
        e = est.update(over_pad(frame(k / 10, k, h=80, tof=90), 3, 20, 10, yaw_cw=-15), True)
    assert (e.x, e.y) == pytest.approx((1.9, 1.2), abs=0.01)
    assert e.yaw == pytest.approx(105.0, abs=1.0)


def test_a_pad_outside_the_layout_or_no_pad_seen_changes_nothing():
    est = PoseEstimator(TwinConfig(), LAYOUT)
    for k in range(20):
        e = est.update(over_pad(frame(k / 10, k, vgx=5, h=80, tof=90), 7, 0, 0), True)
    for k in range(20, 40):
        e = est.update(over_pad(frame(k / 10, k, vgx=5, h=80, tof=90), -1, -100, -100), True)
    assert e.x == pytest.approx(1.95, abs=0.01) and e.fix_t is None


def test_the_pose_says_how_old_its_last_fix_is():
    clock = [T0]
    twin = DroneTwin("1", TwinConfig(), None, wall=lambda: clock[0], mono=lambda: clock[0], pads=LAYOUT)
    pose, _ = twin.on_frame(frame(0.0, 0, h=80, tof=90))
    assert pose.fix_age_s is None
    pose, _ = twin.on_frame(over_pad(frame(0.1, 1, h=80, tof=90), 1, 0, 0))
    assert pose.fix_age_s == 0.0
    pose, _ = twin.on_frame(frame(0.6, 2, h=80, tof=90))
    assert pose.fix_age_s == pytest.approx(0.5)


def test_noisy_fixes_over_a_hovering_drone_are_averaged_not_followed():
    # Fixes with 2 cm of noise per axis, the drone still over m1: the estimate settles well inside one fix's noise.
    rng = random.Random(3)
    est = PoseEstimator(TwinConfig(), LAYOUT)
    errors = []
    for k in range(150):
        e = fixes_over_m1(est, range(k, k + 1), round(rng.gauss(0.0, 2.0)), round(rng.gauss(0.0, 2.0)))
        errors.append(math.hypot(e.x, e.y))
    rms = math.sqrt(sum(v * v for v in errors[50:]) / len(errors[50:]))
    assert rms < 0.01  # one fix alone is off by 2.8 cm rms


def test_a_fix_far_outside_what_the_filter_expects_is_taken_not_ignored():
    # Averaged down to mm over m1, the drone is then seen 30 cm off (a gust the readings did not show).
    est = PoseEstimator(TwinConfig(), LAYOUT)
    fixes_over_m1(est, range(100), 0)
    e = fixes_over_m1(est, range(100, 105), 30)
    assert e.x == pytest.approx(0.30, abs=0.02)


def test_a_short_burst_of_off_fixes_is_not_read_as_a_velocity_once_the_pad_is_out_of_view():
    # Hovering still over m1 (the readings say so, and the drone is there): 10 s of fixes at the pad's centre,
    # then eight in a row 3 cm off (one view of the pad off for a moment), then the descent below the
    # detection band, no fixes. Nothing moved the drone; the estimate must not start moving either.
    est = PoseEstimator(TwinConfig(), LAYOUT)
    fixes_over_m1(est, range(100), 0)
    last_fix = fixes_over_m1(est, range(100, 108), 3)
    for k in range(108, 128):
        e = est.update(over_pad(frame(k / 10, k, h=20, tof=30), -1, -100, -100), True)
    assert abs(e.x - last_fix.x) < 0.005  # no velocity made up from the burst and carried on for 2 s
    assert abs(e.x) < 0.015  # and the burst was weighed against the 10 s of fixes before it
