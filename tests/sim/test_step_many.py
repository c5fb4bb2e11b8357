"""World.step_many: the late steps of a hovering fleet in one pass come out as the steps one by one."""

from __future__ import annotations

import pytest

from common.models import FlightState
from services.sim.world import World
from tests.sim.helpers import CLIENT, DT, Clocked

TICK = [DT * k for k in range(1, 6)]  # one state tick's worth of physics steps


def hovering(**config: object) -> Clocked:
    """Three drones hovering, two parked on the ground."""
    sim = Clocked(["1", "2", "3", "4", "5"], noise=True, drift=(0.05, -0.02), **config)
    for i in range(5):
        sim.send("command", i)
    for i in range(3):
        sim.send("takeoff", i)
    sim.run(6.0)
    assert not sim.world.busy and sim.world.physics.at_rest()
    return sim


def snapshot(world: World) -> list[float]:
    ph, pw = world.physics, world.power
    parts = (ph.position(), ph.drift_vel, pw.battery, pw.temperature, pw.motor_time)
    return [float(v) for part in parts for v in part.ravel()]


def test_a_hovering_fleets_steps_in_one_pass_match_the_steps_one_by_one():
    one_by_one, in_one = hovering(), hovering()
    for _ in range(20):
        start = one_by_one.now
        for t in TICK:
            assert one_by_one.world.step(start + t) == []
        assert in_one.world.step_many([start + t for t in TICK]) == []
        one_by_one.now = in_one.now = start + TICK[-1]
    assert snapshot(in_one.world) == pytest.approx(snapshot(one_by_one.world), rel=1e-12, abs=1e-12)
    # The noise drawn in one call is the steps' noise: the next state datagram is the same.
    assert in_one.world.states() == one_by_one.world.states()
    assert in_one.world.last_step == one_by_one.world.last_step


@pytest.mark.parametrize("why", ["watchdog", "battery"])
def test_a_safety_rule_due_within_the_steps_acts_at_the_same_step(why: str):
    runs = []
    for many in (False, True):
        sim = hovering()
        start = sim.now
        if why == "battery":
            sim.world.power.battery[:] = 1.0 + 0.05  # below land_battery_pct 1 % within the next few steps
        else:
            for d in sim.world.drones:
                d.last_cmd = start - sim.world.params.sim.watchdog_s + 0.3  # the watchdog lands in 0.3 s
        times = [start + DT * k for k in range(1, 40)]
        if many:
            sim.world.step_many(times)
        else:
            for t in times:
                sim.world.step(t)
        runs.append(
            (sim.world.busy, [d.task.kind if d.task else None for d in sim.world.drones], snapshot(sim.world))
        )
    assert runs[0][0] and runs[1][0]  # the drones are landing
    assert runs[1][1] == runs[0][1]
    assert runs[1][2] == pytest.approx(runs[0][2], abs=1e-12)


def test_a_read_answers_without_starting_anything():
    sim = hovering()
    level = str(round(sim.world.drones[0].battery))
    assert [r.text for r in sim.world.read(0, "battery?", CLIENT)] == [level]
    assert not sim.world.busy


def test_a_parked_fleets_step_at_rest_keeps_it_where_it_is():
    sim = Clocked(["1", "2"], noise=True, drift=(0.05, -0.02))
    sim.send("command", 0)
    assert sim.world.physics.at_rest()  # nothing flies: a step moves nothing but the drift
    before = sim.world.physics.position().copy()
    sim.run(2.0)
    assert sim.world.physics.position().tolist() == before.tolist()
    assert sim.truth().flight_state is FlightState.STANDBY
    sim.until_reply("takeoff")
    assert sim.truth().z > 0.7
