"""Mission pads in the sim: detection with mon/mdirection, the state prefix, flying in a pad's frame."""

from __future__ import annotations

import statistics

import pytest

from common import sdk
from common.models import SimFaults, StateFrame
from common.pads import Pad, PadLayout
from services.sim.config import SimConfig
from services.sim.world import World
from tests.sim.helpers import Clocked

UNDER_TAKEOFF = PadLayout(layout=(Pad(id="m1", x=0.1, y=0.05, yaw=90.0), Pad(id="m2", x=1.0, y=0.0, yaw=0.0)))


class PadSim(Clocked):
    """A Tello EDU in a room with pads, driven by a fake clock."""

    def __init__(self, layout: PadLayout = UNDER_TAKEOFF, **config: object):
        super().__init__()
        cfg = SimConfig(**{"noise": False, "mission_pad": True, **config})  # type: ignore[arg-type]
        self.world = World(["1"], cfg.world_params(layout), self.now)

    def frame(self) -> StateFrame:
        data = self.world.datagram(self.world.states()[0])
        return StateFrame.from_datagram("1", 0, 0.0, data)


def test_detection_off_says_minus_2_and_minus_200():
    sim = PadSim().airborne()
    data = sim.world.datagram(sim.world.states()[0])
    assert data.startswith(b"mid:-2;x:-200;y:-200;z:-200;mpry:0,0,0;pitch:")
    f = sim.frame()
    assert (f.mid, f.pad_x, f.pad_y, f.pad_z) == (-2, -200, -200, -200)


def test_on_the_ground_below_the_height_band_no_pad_is_seen():
    sim = PadSim()
    sim.send("command")
    assert sim.send("mon") == ["ok"]
    sim.run(0.2)
    f = sim.frame()
    assert (f.mid, f.pad_x, f.pad_y, f.pad_z) == (-1, -100, -100, -100)


def test_over_a_pad_the_state_gives_the_pad_and_the_drone_in_its_frame():
    sim = PadSim().airborne()
    sim.send("mon")
    sim.send("cw 30")
    sim.run(3.0)
    f = sim.frame()
    # Pad m1 at (0.1, 0.05) with its rocket along world y: the drone at the origin is 5 cm behind
    # it (x -5) and 10 cm to its right (y +10); heading 30 deg clockwise of world x is 120 deg
    # clockwise of the rocket.
    assert (f.mid, f.pad_x, f.pad_y, f.pad_z) == (1, -5, 10, 80)
    assert f.mpry is not None and f.mpry[2] == 120


def test_the_forward_camera_alone_sees_no_floor_pad_and_moff_stops_detection():
    sim = PadSim().airborne()
    sim.send("mon")
    sim.send("mdirection 1")
    sim.run(0.2)
    assert sim.frame().mid == -1
    sim.send("mdirection 2")
    sim.run(0.2)
    assert sim.frame().mid == 1
    sim.send("moff")
    sim.run(0.2)
    assert sim.frame().mid == -2


def test_a_pad_outside_the_cameras_cone_is_not_seen_until_the_drone_is_over_it():
    sim = PadSim().airborne()
    sim.send("mon")
    sim.until_reply("forward 90")
    sim.run(0.2)
    f = sim.frame()
    assert (f.mid, f.pad_x, f.pad_y) == (2, -10, 0)


def test_go_with_a_pad_flies_in_the_pads_frame_whatever_the_drift():
    sim = PadSim().airborne()
    sim.send("mon")
    sim.world.drones[0].apply_faults(SimFaults(drift=(0.0, -0.1)))
    sim.run(1.0)
    sim.world.drones[0].apply_faults(SimFaults(drift=(0.0, 0.0)))
    assert sim.truth().y == pytest.approx(-0.1, abs=0.01)  # odometry does not know
    sim.until_reply("go 50 0 100 40 m1")
    t = sim.truth()
    # 50 cm along m1's rocket (world +y) from its centre, 1 m up.
    assert (t.x, t.y, t.z) == pytest.approx((0.1, 0.55, 1.0), abs=0.01)


def test_a_pad_command_for_a_pad_not_seen_is_an_error_and_the_drone_hovers():
    sim = PadSim().airborne()
    assert sim.send("go 0 0 100 50 m1") == ["Error. Not valid marker"]  # detection is off
    sim.send("mon")
    sim.run(0.2)
    assert sim.send("go 0 0 100 50 m5") == ["Error. Not valid marker"]
    assert sim.send("jump 100 0 80 50 0 m2 m1") == ["Error. Not valid marker"]
    sim.run(1.0)
    t = sim.truth()
    assert t.flying and (t.x, t.y, t.z) == pytest.approx((0.0, 0.0, 0.8), abs=0.01)


def test_jump_flies_over_the_second_pad_and_turns_to_the_yaw_over_it():
    sim = PadSim().airborne()
    sim.send("mon")
    sim.run(0.2)
    # From m1 (rocket along world y): 95 cm to its right is over m2; then 90 deg clockwise of m2's rocket.
    sim.until_reply("jump 5 -90 90 50 90 m1 m2")
    t = sim.truth()
    assert (t.x, t.y, t.z) == pytest.approx((1.0, 0.0, 0.9), abs=0.01)
    assert t.yaw == pytest.approx(-90.0, abs=1.0)


def test_curve_in_a_pads_frame_ends_at_the_second_point():
    sim = PadSim().airborne()
    sim.send("mon")
    sim.run(0.2)
    assert sim.send("curve 50 50 80 0 100 80 30 m1") == ["error"]  # from here that arc's radius is < 0.5 m
    # m1's rocket points along world y: its (x, y) is world (0.1 - y, 0.05 + x).
    sim.until_reply("curve 100 100 80 0 200 80 30 m1")
    t = sim.truth()
    assert (t.x, t.y) == pytest.approx((-1.9, 0.05), abs=0.01)


def test_fixes_are_noisy_by_a_few_cm_and_sometimes_missed():
    sim = PadSim(noise=True, jitter_mps=0.0, slow_drift_mps=0.0).airborne()
    sim.send("mon")
    xs, misses = [], 0
    for k in range(400):
        if k % 50 == 0:
            sim.send("battery?")  # keeps the drone's 15 s watchdog away
        sim.run(0.1)
        f = sim.frame()
        if f.mid == -1:
            misses += 1
        else:
            xs.append(f.pad_x)
    assert 5 <= misses <= 45  # 5 % of 400 detections
    assert 1.0 <= statistics.stdev(xs) <= 4.0  # cm


def test_a_tello_without_pads_does_not_know_mon():
    sim = Clocked()
    sim.send("command")
    assert sim.send("mon") == ["error"]


def test_the_layout_refuses_a_pad_laid_twice():
    with pytest.raises(ValueError, match="m1 laid twice"):
        PadLayout(layout=(Pad(id="m1", x=0, y=0), Pad(id="m1", x=1, y=0)))


def test_pad_fields_survive_the_sdk_text():
    values = Clocked().world.states()[0]
    values.update({"mid": 3, "x": -12, "y": 40, "z": 95, "mpry_pitch": 1, "mpry_roll": -2, "mpry_yaw": 170})
    f = StateFrame.from_datagram("1", 0, 0.0, sdk.format_state_text(values, mission_pad=True))
    assert (f.mid, f.pad_x, f.pad_y, f.pad_z, f.mpry) == (3, -12, 40, 95, (1, -2, 170))
