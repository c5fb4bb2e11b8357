"""The sim knows the map: drones start where it says, stop at obstacles, crash on a hard hit."""

from __future__ import annotations

from pathlib import Path

import pytest

from common import codec
from common.models import SimTruth
from common.worldmap import load_map
from tests.sim.helpers import Clocked

ROOM = load_map(Path(__file__).resolve().parents[2] / "deploy" / "room.geojson")


def flying(ids: list[str] | None = None, **config: object) -> Clocked:
    sim = Clocked(ids or ["2"], worldmap=ROOM, **config)
    for i in range(len(sim.world.drones)):
        sim.send("command", i)
        sim.until_reply("takeoff", index=i)
    return sim


def truth(sim: Clocked, index: int = 0) -> SimTruth:
    return sim.world.truths(0.0)[index]


def test_drones_start_at_their_map_start_points() -> None:
    sim = Clocked(["1", "2", "3"], worldmap=ROOM)
    assert [(t.x, t.y) for t in sim.world.truths(0.0)] == [(0.0, 1.0), (0.0, 0.0), (0.0, -1.0)]


def test_slow_move_into_the_pillar_stops_at_it_without_a_crash() -> None:
    sim = flying()
    sim.send("speed 30")
    sim.run(0.1)
    assert sim.send("forward 400") == []
    replies = sim.run(12.0)
    t = truth(sim)
    assert replies == []  # the move never finished: the drone was stopped, as after `stop`
    assert t.collision is not None and t.collision.what == "obstacle pillar" and not t.collision.crashed
    assert t.x == pytest.approx(2.2 - 0.1, abs=0.02)  # the pillar's face minus the drone's radius
    assert t.flying and t.z == pytest.approx(0.8)


def test_fast_hit_cuts_the_motors_and_the_drone_falls() -> None:
    sim = flying()
    sim.send("rc 0 100 0 0")  # 1 m/s forward at full stick, above the 0.8 m/s crash speed
    sim.run(4.0)
    t = truth(sim)
    assert t.collision is not None and t.collision.crashed and t.collision.speed > 0.8
    assert not t.flying and t.z == 0.0 and t.x < 2.2
    assert sim.send("forward 50") == ["error Motor stop"]


def test_wall_of_the_room_stops_a_drone_and_takeoff_clears_the_collision() -> None:
    sim = flying(["1"])  # starts at y = 1, the wall at y = 3
    sim.send("speed 30")
    sim.run(0.1)
    sim.send("left 300")
    sim.run(10.0)
    t = truth(sim)
    assert t.collision is not None and t.collision.what == "wall"
    assert t.y == pytest.approx(2.9, abs=0.02)
    sim.until_reply("land")
    sim.until_reply("takeoff")
    assert truth(sim).collision is None


def test_truth_without_collision_field_still_decodes() -> None:
    old = SimTruth(id="1", t=0.0, x=0, y=0, z=0, yaw=0, vx=0, vy=0, vz=0, flying=False, battery=90.0)
    payload = codec.to_msgpack(old)
    assert codec.decode(payload, SimTruth).collision is None
    with_hit = flying()
    with_hit.send("rc 0 100 0 0")
    with_hit.run(4.0)
    back = codec.decode(codec.to_msgpack(truth(with_hit)), SimTruth)
    assert back.collision is not None and back.collision.crashed


def test_a_drone_the_wind_presses_against_a_wall_reports_no_ground_speed() -> None:
    from common.models import SimFaults

    sim = flying(["1"])  # starts at y = 1, the wall at y = 3
    sim.world.apply_faults(0, SimFaults(drift=(0.0, 0.4)))
    sim.run(3.0)
    assert sim.world.states([0])[0]["vgy"] == pytest.approx(-4.0)  # drifting left at 0.4 m/s: vgy right
    sim.run(4.0)  # at the wall by now, held there
    t = truth(sim)
    assert t.collision is not None and t.collision.what == "wall" and t.y == pytest.approx(2.9, abs=0.05)
    values = sim.world.states([0])[0]
    assert (values["vgx"], values["vgy"]) == (0.0, 0.0), "its optical flow sees the floor stand still"
