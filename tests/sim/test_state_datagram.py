"""The state datagram: exact SDK text, the real drone's units, signs and quantization."""

from __future__ import annotations

import pytest

from common import sdk
from tests.sim.helpers import Clocked


def datagram(sim: Clocked) -> bytes:
    return sim.world.datagram(sim.world.states()[0])


@pytest.mark.parametrize("mission_pad", [False, True])
def test_state_text_parses_with_and_without_mission_pad(mission_pad):
    sim = Clocked(mission_pad=mission_pad, noise=True)
    data = datagram(sim)
    assert data.endswith(b";\r\n")
    assert data.startswith(b"mid:-2;x:-200;y:-200;z:-200;mpry:0,0,0;") == mission_pad  # detection off
    values = sdk.parse_state_text(data)
    assert set(sdk.STATE_FIELDS) <= set(values)


def test_integer_fields_are_integers_in_the_text():
    sim = Clocked(noise=True).airborne()
    sim.send("rc 20 40 10 30")
    sim.run(0.7)
    pairs = dict(p.split(":", 1) for p in datagram(sim).decode().strip().rstrip(";").split(";"))
    for f in sdk.STATE_INT_FIELDS:
        int(pairs[f])
    assert len(pairs["baro"].split(".")[1]) == 2


def test_on_the_ground_tof_is_about_10_h_is_0_and_agz_about_minus_1000():
    v = Clocked().world.states()[0]
    assert v["tof"] == 10 and v["h"] == 0 and v["agz"] == pytest.approx(-1000, abs=5)
    assert v["bat"] == 100 and v["time"] == 0


def test_in_the_air_tof_h_and_baro_follow_the_height():
    sim = Clocked().airborne()
    v0 = Clocked().world.states()[0]
    v = sim.world.states()[0]
    assert v["h"] == 80 and v["tof"] == 90
    assert v["baro"] - v0["baro"] == pytest.approx(0.8, abs=0.01)


def test_velocity_is_body_frame_dm_per_s_with_y_right_and_z_down():
    sim = Clocked().airborne()
    sim.send("cw 90")
    sim.run(2.0)
    sim.send("rc 50 100 -50 0")  # right 0.5 m/s, forward 1 m/s, down 0.4 m/s
    sim.run(0.5)
    sim.run(0.5)
    v = sim.world.states()[0]
    assert (v["vgx"], v["vgy"], v["vgz"]) == (10, 5, 4)
    assert v["yaw"] == 90  # clockwise positive


def test_world_frame_and_cm_per_s_are_configurable():
    sim = Clocked(velocity_unit="cm/s", velocity_frame="world").airborne()
    sim.send("cw 90")
    sim.run(2.0)
    sim.send("rc 0 100 0 0")  # forward after cw 90: world -y, i.e. to the right of the start heading
    sim.run(1.0)
    v = sim.world.states()[0]
    assert (v["vgx"], v["vgy"], v["vgz"]) == (0, 100, 0)


def test_yaw_wraps_to_plus_minus_180():
    sim = Clocked().airborne()
    sim.until_reply("cw 200")
    assert sim.world.states()[0]["yaw"] == -160


def test_accelerating_forward_pitches_nose_down():
    sim = Clocked().airborne()
    sim.send("forward 300")
    sim.run(0.2)
    v = sim.world.states()[0]
    assert v["pitch"] < 0 and v["agx"] > 100
