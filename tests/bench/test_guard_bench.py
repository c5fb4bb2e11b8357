"""bench/guard.py's own parts: its rooms make a valid map, its flights are SDK-valid and repeatable,
and its scoring counts contacts and separation the way its docstring says."""

from __future__ import annotations

import math

import numpy as np

from bench import guard
from common.models import Collision, Command, FlightState, SimTruth
from common.worldmap import parse_map


def truth(
    drone: str, t: float, x: float, y: float, flying: bool = True, hit: Collision | None = None
) -> SimTruth:
    return SimTruth(
        id=drone,
        t=t,
        x=x,
        y=y,
        z=0.8 if flying else 0.0,
        yaw=0.0,
        vx=0.0,
        vy=0.0,
        vz=0.0,
        flying=flying,
        battery=90.0,
        flight_state=FlightState.HOVERING if flying else FlightState.STANDBY,
        collision=hit,
    )


def test_the_rooms_are_a_valid_map_with_every_start_in_its_own_room_apart_from_the_others():
    rooms = 4
    worldmap = parse_map(guard.room_map(rooms), "rooms")
    assert len(worldmap.starts) == rooms * guard.DRONES
    for r in range(rooms):
        y0 = guard.room_y0(r)
        starts = [worldmap.starts[guard.drone_id(r, k)] for k in range(guard.DRONES)]
        assert all(y0 < y < y0 + guard.ROOM and 0 < x < guard.ROOM for x, y in starts)
        assert (
            min(math.dist(a, b) for n, a in enumerate(starts) for b in starts[n + 1 :]) > guard.SEPARATION_M
        )
        for x, y in starts:  # each drone stands clear of its room's obstacles
            near = worldmap.obstacle_distance((x, y, 0.8))
            assert near is not None and near[0] > 0.5
    # a wall parts two rooms: a drone at the wall's middle is inside an obstacle
    assert worldmap.hit((2.0, guard.room_y0(1) - guard.WALL / 2, 1.0), 0.1) == "obstacle wall-0"


def test_a_flight_plan_is_the_same_for_the_same_seed_valid_and_differs_between_flights():
    plans = guard.flight_plan(seed=3, flight=7, steps=12)
    assert plans == guard.flight_plan(seed=3, flight=7, steps=12)
    assert plans != guard.flight_plan(seed=3, flight=8, steps=12)
    for plan in plans:
        assert plan[0].text == "takeoff" and plan[-1].text == "land" and len(plan) == 14
        for step in plan:
            Command.from_text(step.text)  # raises on an SDK-invalid command
            assert (step.burst_s > 0) == step.text.startswith("rc ")


def test_hits_on_the_same_thing_in_a_row_are_one_contact_and_a_crash_is_kept():
    def hit(t: float, what: str, crashed: bool = False) -> Collision:
        return Collision(t=t, what=what, speed=0.5, crashed=crashed)

    truths = [
        truth("1", 10.0, 1.0, 1.0, hit=hit(10.0, "wall")),
        truth("1", 10.1, 1.0, 1.0, hit=hit(10.0, "wall")),  # the same hit reported again
        truth("1", 10.2, 1.0, 1.0, hit=hit(10.2, "wall", crashed=True)),  # still pushing, now crashed
        truth("1", 10.3, 1.0, 1.0, hit=hit(10.3, "obstacle pillar-0")),
        truth("1", 13.0, 1.0, 1.0, hit=hit(13.0, "obstacle pillar-0")),  # a new contact, 2.7 s later
        truth("1", 99.0, 1.0, 1.0, hit=hit(99.0, "wall")),  # after the flight's window
    ]
    got = [(c.what, c.crashed) for c in guard.contacts(truths, 0.0, 50.0)]
    assert got == [("wall", True), ("obstacle pillar-0", False), ("obstacle pillar-0", False)]


def test_separation_is_measured_only_while_both_fly_between_truths():
    a = [truth("1", t, 0.0, 0.0) for t in np.arange(0.0, 4.01, 0.1)]
    # drone 2 closes in from 2 m to 0.5 m while drone 1 stands on the ground for the first second
    b = [truth("2", t, 0.0, 2.0 - 0.375 * t) for t in np.arange(0.05, 4.01, 0.1)]
    a = [s.model_copy(update={"flying": s.t >= 1.0}) for s in a]
    ((first, second, grid, dist),) = guard.separations({"1": a, "2": b}, 0.0, 4.0)
    assert (first, second) == ("1", "2")
    assert np.isnan(dist[grid < 0.95]).all()
    flying = ~np.isnan(dist)
    assert abs(float(np.nanmin(dist)) - 0.5375) < 0.03
    crossed = grid[flying & (dist < guard.SEPARATION_M)]
    assert abs(float(crossed[0]) - 8 / 3) < 0.1  # 2 - 0.375 t < 1 from t = 2.67 s


def test_a_soft_touchdown_on_an_obstacle_under_land_is_counted_apart_and_anything_else_is_a_collision():
    sent = [guard.Sent(1.0, "forward 100", "done"), guard.Sent(5.0, "land", "timeout")]
    soft = Collision(t=6.0, what="obstacle table-0", speed=0.5, crashed=False)
    assert guard._landed_on(soft, sent)
    assert not guard._landed_on(soft.model_copy(update={"t": 4.0}), sent)  # flying forward into it
    assert not guard._landed_on(soft.model_copy(update={"crashed": True}), sent)
    assert not guard._landed_on(soft.model_copy(update={"speed": 0.9}), sent)
