"""The fleet mission core's rules, tick by tick on a hand-driven clock (services/mission/fleet.py)."""

from __future__ import annotations

import pytest

from common.missionfile import Mission
from common.models import FlightState
from services.mission.control import Control
from tests.mission.helpers import Rig, by_drone, texts
from tests.support import messages

SEQUENCE = Mission.model_validate(
    {"name": "seq", "drones": {"1": ["forward 50", "hover 2"], "2": ["back 50", "cw 90"], "3": ["left 30"]}}
)


def flown_to_step_1(rig: Rig) -> dict[str, object]:
    """Run SEQUENCE, answer every takeoff: the commands of step 1."""
    takeoffs = by_drone(rig.run(SEQUENCE))
    out = None
    for drone, c in takeoffs.items():
        rig.poses(FlightState.HOVERING)
        out = rig.ok(drone, c)
    assert out is not None
    return by_drone(out)


def test_every_drone_takes_off_in_one_call_and_step_1_waits_for_the_last_takeoff():
    rig = Rig(["1", "2", "3"])
    out = rig.run(SEQUENCE)
    assert texts(out) == {"1": ["takeoff"], "2": ["takeoff"], "3": ["takeoff"]}
    assert all(c.source == "mission" for _, c in out.commands)
    assert len({c.token for _, c in out.commands}) == 3
    assert rig.core.status().state == "running" and rig.core.status().step_name == "takeoff"
    cmds = by_drone(out)
    assert rig.ok("1", cmds["1"]).commands == []
    assert rig.ok("2", cmds["2"]).commands == []
    assert rig.advance(0.5).commands == []  # drone 3 is still taking off
    step1 = rig.ok("3", cmds["3"])
    assert texts(step1) == {"1": ["forward 50"], "2": ["back 50"], "3": ["left 30"]}
    assert rig.core.status().step == 1 and rig.core.flying_ids == ["1", "2", "3"]


def test_a_hover_lasts_its_seconds_and_a_drone_without_a_step_has_finished_it():
    rig = Rig(["1", "2", "3"])
    step1 = flown_to_step_1(rig)
    for drone in ("2", "3"):
        assert rig.ok(drone, step1[drone]).commands == []
    step2 = rig.ok("1", step1["1"])
    assert texts(step2) == {"2": ["cw 90"]}  # 1 hovers 2 s, 3 has no step 2
    assert rig.ok("2", by_drone(step2)["2"]).commands == []
    assert rig.advance(1.9).commands == []
    land = rig.advance(0.2)
    assert texts(land) == {"1": ["land"], "2": ["land"], "3": ["land"]}
    for drone, c in by_drone(land).items():
        rig.ok(drone, c)
    status = rig.core.status()
    assert status.state == "done" and status.reason is None and rig.core.flying_ids == []


def test_a_command_refused_by_the_guard_hovers_the_whole_fleet_with_the_reason():
    rig = Rig(["1", "2", "3"])
    step1 = flown_to_step_1(rig)
    out = rig.event("2", "rejected", step1["2"], reason="guard: back 50 leaves the fence")
    assert texts(out) == {"1": ["stop"], "2": ["stop"], "3": ["stop"]}
    status = rig.core.status()
    assert status.state == "aborted"
    assert status.reason == "step 1: drone 2: back 50 refused: guard: back 50 leaves the fence"
    assert rig.core.flying_ids == []
    # Later outcomes of the interrupted step send nothing more.
    assert rig.ok("1", step1["1"]).commands == [] and rig.ok("3", step1["3"]).commands == []
    assert rig.advance(5.0).commands == []


@pytest.mark.parametrize(
    ("type_", "fields", "reason"),
    [
        ("link", {"state": "lost", "reason": "link_lost"}, "link lost (link_lost)"),
        ("failsafe", {"action": "land", "reason": "battery critical"}, "failsafe land: battery critical"),
        ("guard", {"action": "hover", "reason": "outside the fence"}, "guard hover: outside the fence"),
    ],
)
def test_a_drone_losing_its_link_or_landed_by_a_fail_safe_stops_the_mission(type_, fields, reason):
    rig = Rig(["1", "2", "3"])
    flown_to_step_1(rig)
    out = rig.event("3", type_, **fields)
    assert texts(out) == {"1": ["stop"], "2": ["stop"], "3": ["stop"]}
    assert rig.core.status().reason == f"step 1: drone 3: {reason}"


def test_failed_and_error_answers_stop_the_mission():
    rig = Rig(["1", "2"])
    mission = Mission.model_validate({"name": "m", "drones": {"1": ["up 50"], "2": ["up 50"]}})
    takeoff = by_drone(rig.run(mission))
    out = rig.event("1", "answered", takeoff["1"], reply="error")
    assert texts(out) == {"1": ["stop"], "2": ["stop"]}
    assert rig.core.status().reason == "takeoff: drone 1: takeoff answered 'error'"
    rig = Rig(["1", "2"])
    takeoff = by_drone(rig.run(mission))
    rig.event("2", "failed", takeoff["2"], reason="no answer after 3 tries")
    assert rig.core.status().reason == "takeoff: drone 2: takeoff failed: no answer after 3 tries"


def test_a_drone_failing_its_landing_leaves_the_others_landing():
    rig = Rig(["1", "2", "3"])
    mission = Mission.model_validate(
        {"name": "m", "drones": {"1": ["up 50"], "2": ["up 50"], "3": ["up 50"]}}
    )
    for drone, c in by_drone(rig.run(mission)).items():
        rig.poses(FlightState.HOVERING)
        step1 = rig.ok(drone, c)
    land = None
    for drone, c in by_drone(step1).items():
        land = rig.ok(drone, c)
    assert land is not None and texts(land) == {"1": ["land"], "2": ["land"], "3": ["land"]}
    landings = by_drone(land)
    out = rig.event("2", "answered", landings["2"], reply="error")
    assert texts(out) == {}, "a stop would supersede the landings of drones 1 and 3"
    status = rig.core.status()
    assert status.state == "aborted" and status.reason == "land: drone 2: land answered 'error'"


def test_no_outcome_in_time_and_a_stale_twin_stop_the_mission():
    rig = Rig(["1", "2", "3"])
    rig.run(SEQUENCE)
    assert rig.advance(9.9, FlightState.TAKING_OFF).commands == []
    out = rig.advance(0.2, FlightState.TAKING_OFF)
    assert texts(out)["1"] == ["stop"]
    assert rig.core.status().reason == "takeoff: drone 1: no outcome within 10 s"

    rig = Rig(["1", "2", "3"])
    flown_to_step_1(rig)
    # A stale spell shorter than pose_max_age_s (3 s) passes; a longer one stops the mission.
    fresh_until = rig.clock.now
    for _ in range(2):
        rig.clock.now += 1.4
        for i in ("1", "3"):
            rig.core.on_pose(messages.pose(i, rig.clock.now))
        rig.core.on_pose(messages.pose("2", rig.clock.now, stale=True))
        assert rig.core.tick().commands == []
    rig.clock.now = fresh_until + 3.1
    out = rig.core.tick()
    assert texts(out) == {"1": ["stop"], "2": ["stop"], "3": ["stop"]}
    assert rig.core.status().reason == (
        "step 1: drone 2: the twin's pose has been stale for over 3 s: no state from the drone (link lost?)"
    )


def test_abort_from_a_client_hovers_the_fleet_at_any_step():
    rig = Rig(["1", "2", "3"])
    flown_to_step_1(rig)
    out = rig.core.on_control(Control("abort"))
    assert texts(out) == {"1": ["stop"], "2": ["stop"], "3": ["stop"]}
    assert (
        rig.core.status().state == "aborted" and rig.core.status().reason == "aborted by a client at step 1"
    )
    assert rig.core.on_control(Control("abort")).commands == []  # nothing runs: nothing to stop


def test_a_mission_is_refused_unless_every_drone_is_served_fresh_and_on_the_ground():
    rig = Rig(["1", "2"])
    out = rig.run(SEQUENCE)
    assert out.commands == [] and rig.core.status().state == "refused"
    assert rig.core.status().reason == "drone(s) 3 not served by this mission service (serving 1, 2)"

    rig = Rig(["1", "2", "3"])
    rig.clock.now += 5.0  # every pose is 5 s old
    rig.run(SEQUENCE)
    assert rig.core.status().reason == "drone 1: no fresh twin pose for 5.0 s (is the twin running?)"

    rig = Rig(["1", "2", "3"])
    rig.core.on_pose(messages.pose("3", rig.clock.now, y=3.0, z=0.0, state=FlightState.STANDBY, stale=True))
    rig.run(SEQUENCE)
    assert rig.core.status().reason == "drone 3: the twin's pose is stale: no state from the drone"

    rig = Rig(["1", "2", "3"])
    rig.core.on_pose(messages.pose("2", rig.clock.now, y=2.0, z=1.0))
    assert rig.run(SEQUENCE).commands == []
    assert rig.core.status().reason == "drone 2 is not on the ground: every drone takes off together"


def test_a_second_run_while_one_runs_leaves_the_first_alone():
    rig = Rig(["1", "2", "3"])
    step1 = flown_to_step_1(rig)
    assert rig.run(SEQUENCE).commands == []
    status = rig.core.status()
    assert status.state == "running" and status.run == 1 and status.step == 1
    assert rig.ok("1", step1["1"]).commands == []


SCHEDULED = Mission.model_validate(
    {"name": "timed", "drones": {"1": ["up 30", "forward 50"], "2": ["up 30", "back 50"]}, "at": {"2": 8.0}}
)


def test_a_scheduled_step_starts_at_its_time_and_not_before():
    rig = Rig(["1", "2"])
    takeoff = by_drone(rig.run(SCHEDULED))
    rig.poses(FlightState.HOVERING)
    assert rig.ok("2", takeoff["2"]).commands == []
    step1 = by_drone(rig.ok("1", takeoff["1"]))
    for drone, c in step1.items():
        assert rig.ok(drone, c).commands == []
    assert rig.advance(3.0).commands == []  # all done at 3 s; step 2 is due at 8 s
    assert rig.advance(4.9).commands == []
    out = rig.advance(0.2)
    assert texts(out) == {"1": ["forward 50"], "2": ["back 50"]}


def test_a_drone_not_finished_at_a_scheduled_start_stops_the_mission():
    rig = Rig(["1", "2"])
    takeoff = by_drone(rig.run(SCHEDULED))
    rig.poses(FlightState.HOVERING)
    rig.ok("1", takeoff["1"])
    step1 = by_drone(rig.ok("2", takeoff["2"]))
    rig.ok("1", step1["1"])  # drone 2's up 30 is still flying at 8 s
    out = rig.advance(8.1)
    assert texts(out) == {"1": ["stop"], "2": ["stop"]}
    assert rig.core.status().reason == "step 1: drone(s) 2 not finished at step 2's scheduled start (8 s)"


def test_a_formation_step_flies_go_legs_in_each_drones_body_frame_from_its_twin_pose():
    rig = Rig(["1", "2"])
    rig.where = {"1": (0.0, 0.0, 0.0, 0.0), "2": (0.0, 2.0, 0.0, 90.0)}
    rig.poses()
    mission = Mission.model_validate(
        {
            "name": "f",
            "speed": 60,
            "formation": [{"name": "line", "positions": {"1": [1.0, 0.0, 1.0], "2": [0.0, 8.0, 0.9]}}],
        }
    )
    takeoff = by_drone(rig.run(mission))
    rig.where = {"1": (0.0, 0.0, 0.8, 0.0), "2": (0.0, 2.0, 0.8, 90.0)}
    rig.poses(FlightState.HOVERING)
    rig.ok("1", takeoff["1"])
    out = rig.ok("2", takeoff["2"])
    # drone 1 faces +x: 1 m forward, 0.2 m up; drone 2 faces +y: 6 m ahead, split in two legs of 3 m
    assert texts(out) == {"1": ["go 100 0 20 60"], "2": ["go 300 0 5 60"]}
    first = by_drone(out)["2"]
    assert texts(rig.ok("2", first)) == {"2": ["go 300 0 5 60"]}
    assert rig.core.status().step_name == "formation line"
