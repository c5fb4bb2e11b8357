"""The guard: commands checked against the map and the other drones, tick by tick, no sockets."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from common.models import Command, Event, FlightState, Pose
from common.worldmap import load_map
from services.driver.guard import Guard, GuardParams, Verdict, guard_tick, guarded_submit
from services.driver.safety import DroneSafety, Limits

ROOM = load_map(Path(__file__).resolve().parents[2] / "deploy" / "room.geojson")


@dataclass
class Wall:
    """The guard's wall clock, set by the test: a pose's age is this minus the pose's `t`."""

    t: float = 0.0

    def __call__(self) -> float:
        return self.t


def make(params: GuardParams | None = None, wall: Wall | None = None) -> Guard:
    return Guard(ROOM, params or GuardParams(), clock=Wall() if wall is None else wall)


def pose(
    drone_id: str,
    x: float,
    y: float,
    z: float = 1.0,
    yaw: float = 0.0,
    t: float = 0.0,
    stale: bool = False,
    flight_state: FlightState | None = None,
    **kw: float,
) -> Pose:
    """A twin pose; a stale one's flight state is Unknown, as the twin publishes it (docs/design.md)."""
    fields = {"vx": 0.0, "vy": 0.0, "vz": 0.0, **kw}
    state = flight_state or (FlightState.UNKNOWN if stale else FlightState.HOVERING)
    return Pose(id=drone_id, t=t, x=x, y=y, z=z, yaw=yaw, flight_state=state, stale=stale, **fields)


def cmd(text: str) -> Command:
    return Command.from_text(text, source="test")


def test_move_into_the_pillar_is_refused_with_its_reason() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 0.0), now=10.0)
    verdict = guard.check("1", cmd("forward 400"), now=10.1)
    assert verdict.command is None
    assert (
        verdict.refusal is not None
        and "forward 400" in verdict.refusal
        and "obstacle pillar" in verdict.refusal
    )
    assert guard.check("1", cmd("forward 100"), now=10.1).command == cmd("forward 100")


def test_the_path_follows_the_twins_heading_and_go_and_curve_are_checked() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 0.0, yaw=90.0), now=0.0)  # facing +y: forward 400 runs into the wall
    assert "fence" in (guard.check("1", cmd("forward 400"), 0.1).refusal or "")
    assert "pillar" in (guard.check("1", cmd("go 0 -400 0 50"), 0.1).refusal or "")  # right of +y is +x
    assert guard.check("1", cmd("curve 100 100 0 200 0 0 30"), 0.1).command is None  # bulges out the wall
    assert guard.check("1", cmd("curve 30 -30 0 150 0 0 30"), 0.1).command is not None


def test_turns_landing_and_reads_always_pass_even_without_a_pose() -> None:
    guard = make()
    for text in ("land", "stop", "emergency", "cw 90", "battery?", "speed 50"):
        assert guard.check("1", cmd(text), 0.0).command == cmd(text)


def test_without_a_fresh_pose_the_policy_refuses_or_warns() -> None:
    refuse = make()
    assert "no fresh twin pose" in (refuse.check("1", cmd("forward 50"), 0.0).refusal or "")
    refuse.on_pose(pose("1", 0.0, 0.0), now=0.0)
    assert refuse.check("1", cmd("forward 50"), 0.4).command is not None
    assert refuse.check("1", cmd("forward 50"), 0.6).command is None  # older than pose_max_age_s
    warn = make(GuardParams(stale_policy="warn"))
    verdict = warn.check("1", cmd("forward 50"), 0.0)
    assert verdict.command is not None
    assert [(e.type, e.id) for e in verdict.events] == [("guard", "1")] and "unchecked" in (
        verdict.events[0].reason or ""
    )


def test_rc_without_a_fresh_pose_is_answered_with_a_hover_not_left_to_the_last_stick() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 0.0), now=0.0)
    assert guard.check("1", cmd("rc 0 50 0 0"), 0.1).command == cmd("rc 0 50 0 0")
    verdict = guard.check("1", cmd("rc 0 60 0 0"), 0.9)  # the pose is older than pose_max_age_s
    assert verdict.command is not None and verdict.command.sdk_text() == "rc 0 0 0 0"
    assert [(e.type, e.action) for e in verdict.events] == [("guard", "hover")]
    assert "no fresh twin pose" in (verdict.events[0].reason or "")


def test_a_drone_under_rc_whose_pose_goes_stale_is_held_once_by_the_periodic_check() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 0.0), now=0.0)
    assert guard.check("1", cmd("rc 0 50 0 0"), 0.1).command == cmd("rc 0 50 0 0")
    assert guard.tick(0.2, {"1": True}) == []  # fresh and clear: it flies on
    held = guard.tick(1.0, {"1": True})  # no pose since 0.0: older than pose_max_age_s
    assert [(i, c.sdk_text(), n.action) for i, c, n in held] == [("1", "rc 0 0 0 0", "hover")]
    assert guard.tick(2.0, {"1": True}) == []  # once, not on every check
    warn = make(GuardParams(stale_policy="warn"))
    warn.on_pose(pose("1", 0.0, 0.0), now=0.0)
    warn.check("1", cmd("rc 0 50 0 0"), 0.1)
    assert warn.tick(1.0, {"1": True}) == []  # "warn" lets it fly on, as it passes stale commands


def test_rc_toward_the_fence_is_answered_with_a_hover() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 2.3), now=0.0)  # 0.7 m from the wall at y = 3
    verdict = guard.check("1", cmd("rc -100 0 0 0"), 0.05)  # full stick left: 1 m in 1 s
    assert verdict.command == Command(cmd="rc", args=(0, 0, 0, 0), source="guard")
    assert verdict.events[0].action == "hover" and "fence" in (verdict.events[0].reason or "")
    assert guard.check("1", cmd("rc 100 0 0 0"), 0.05).command == cmd("rc 100 0 0 0")  # away is fine


def test_rc_that_reaches_the_fence_later_is_held_by_the_periodic_check() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 1.0), now=0.0)
    assert guard.check("1", cmd("rc -50 0 0 0"), 0.0).command == cmd("rc -50 0 0 0")  # 0.5 m/s left
    assert guard.tick(0.0, {"1": True}) == []
    guard.on_pose(pose("1", 0.0, 2.5, vy=0.5), now=3.0)
    held = guard.tick(3.0, {"1": True})
    assert [(i, c.sdk_text(), n.action) for i, c, n in held] == [("1", "rc 0 0 0 0", "hover")]


def test_a_drone_outside_the_fence_hovers_then_lands() -> None:
    guard = make(GuardParams(outside_hover_s=2.0))
    guard.on_pose(pose("1", 0.0, 3.2), now=0.0)
    first = guard.tick(0.0, {"1": True})
    assert [(c.cmd, n.action) for _, c, n in first] == [("stop", "hover")]
    assert "outside the fence by 0.20 m" in (first[0][2].reason or "")
    guard.on_pose(pose("1", 0.0, 3.2), now=1.0)
    assert guard.tick(1.0, {"1": True}) == []
    guard.on_pose(pose("1", 0.0, 3.2), now=2.1)
    assert [(c.cmd, n.action) for _, c, n in guard.tick(2.1, {"1": True})] == [("land", "land")]
    guard.on_pose(pose("1", 0.0, 3.2), now=2.5)
    assert guard.tick(2.5, {"1": True}) == []  # one landing, not one per check


def test_a_drone_taking_off_below_the_floor_by_its_drift_is_not_outside() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 0.0, z=-0.004), now=0.0)  # the twin's height a few mm under the floor
    assert guard.tick(0.0, {"1": True}) == []
    guard.on_pose(pose("1", 0.0, 0.0, z=ROOM.fence.ceiling + 0.1), now=1.0)
    assert [(c.cmd, n.action) for _, c, n in guard.tick(1.0, {"1": True})] == [("stop", "hover")]


def test_two_drones_converging_under_rc_are_stopped() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 1.0), now=0.0)
    guard.on_pose(pose("2", 0.0, -0.2, vy=0.5), now=0.0)  # drone 2 flies toward drone 1 at 0.5 m/s
    verdict = guard.check("1", cmd("rc 100 0 0 0"), 0.0)  # drone 1 right, toward drone 2, at 1 m/s
    assert verdict.command is not None and verdict.command.args == (0, 0, 0, 0)
    assert "converges on drone 2" in (verdict.events[0].reason or "")
    assert guard.check("1", cmd("rc -100 0 0 0"), 0.0).command == cmd("rc -100 0 0 0")  # apart: fine


def test_a_move_closer_than_the_separation_to_another_drone_or_its_target_is_refused() -> None:
    guard = make(GuardParams(separation_m=1.0))
    guard.on_pose(pose("1", 0.0, 1.0), now=0.0)
    guard.on_pose(pose("2", 0.0, -1.0), now=0.0)
    assert "drone 2" in (guard.check("1", cmd("right 150"), 0.1).refusal or "")
    assert guard.check("2", cmd("forward 150"), 0.1).command is not None  # drone 2 will be at (1.5, -1)
    refusal = guard.check("1", cmd("go 150 -150 0 50"), 0.2).refusal or ""
    assert "within 0.50 m of drone 2" in refusal  # where drone 2's accepted move takes it


def test_the_hook_turns_a_refusal_into_a_rejected_event_and_passes_the_rest() -> None:
    safety = DroneSafety(Limits(), "1")
    guard = make()
    guard.on_pose(pose("1", 0.0, 0.0), now=0.0)
    out = guarded_submit(guard, safety, "1", b"forward 400", 0.1)
    assert [a for a in out if isinstance(a, Event)][0].type == "rejected"
    assert "obstacle pillar" in (out[0].reason or "") and safety.rejected == 1
    out = guarded_submit(guard, safety, "1", b"forward 100", 0.1)
    assert [a.type for a in out if isinstance(a, Event)][0] == "accepted"
    assert guarded_submit(None, DroneSafety(Limits(), "1"), "1", b"forward 400", 0.1)[0].type == "accepted"


def test_guard_tick_submits_its_hover_through_the_safety_core() -> None:
    safety = DroneSafety(Limits(), "1")
    safety.fs.flying = True
    guard = make()
    guard.on_pose(pose("1", 0.0, 3.2), now=0.0)
    out = guard_tick(guard, {"1": safety}, 0.0)["1"]
    events = [a for a in out if isinstance(a, Event)]
    assert [e.type for e in events][:2] == ["guard", "accepted"] and events[1].cmd == "stop"
    assert guard_tick(None, {"1": safety}, 0.0) == {}


@pytest.mark.parametrize("text", ["takeoff"])
def test_takeoff_under_the_table_is_refused(text: str) -> None:
    guard = make()
    guard.on_pose(pose("1", 3.7, 2.0, z=0.0), now=0.0)
    assert "table" in (guard.check("1", cmd(text), 0.1).refusal or "")


def test_a_pose_that_arrives_late_is_as_old_as_its_own_time() -> None:
    wall = Wall(10.0)
    guard = make(wall=wall)
    guard.on_pose(pose("1", 0.0, 0.0, t=9.4), now=100.0)  # estimated 0.6 s ago, arriving only now
    assert "no fresh twin pose" in (guard.check("1", cmd("forward 50"), 100.0).refusal or "")
    guard.on_pose(pose("1", 0.0, 0.0, t=9.9), now=100.0)
    assert guard.check("1", cmd("forward 50"), 100.0).command is not None


def test_a_move_after_a_turn_the_pose_does_not_show_yet_is_checked_on_the_new_heading() -> None:
    wall = Wall(0.0)
    guard = make(wall=wall)
    guard.on_pose(pose("1", 0.0, 2.0, yaw=0.0), now=0.0)  # facing +x, 1 m from the wall at y = 3
    assert guard.check("1", cmd("ccw 90"), 0.0).command == cmd("ccw 90")
    wall.t = 1.0
    guard.on_pose(pose("1", 0.0, 2.0, yaw=0.0, t=0.9), now=1.0)  # the twin still shows the old heading
    refusal = guard.check("1", cmd("forward 150"), 1.0).refusal or ""
    assert "forward 150" in refusal and "fence" in refusal  # facing +y, it would fly into the wall
    guard.on_pose(pose("1", 0.0, 2.0, yaw=90.0, t=1.0), now=1.0)  # the turn shows: the pose rules again
    assert guard.check("1", cmd("forward 50"), 1.0).command is not None


def test_a_move_sent_behind_one_still_flying_is_checked_from_where_that_one_ends() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 1.0), now=0.0)
    assert guard.check("1", cmd("left 100"), 0.0).command is not None  # to (0, 2)
    guard.on_pose(pose("1", 0.0, 1.1), now=0.2)  # on its way
    assert "fence" in (guard.check("1", cmd("left 100"), 0.2).refusal or "")  # (0, 2) -> (0, 3): the wall
    guard.on_pose(pose("1", 0.0, 2.0), now=2.0)  # arrived: from here on, the pose
    assert guard.check("1", cmd("right 100"), 2.0).command is not None


def test_a_stale_neighbour_counts_at_its_last_position_grown_by_its_possible_travel() -> None:
    wall = Wall(0.0)
    guard = make(wall=wall)
    guard.on_pose(pose("2", 0.0, 1.6, stale=True), now=0.0)  # the twin lost drone 2 there
    guard.on_pose(pose("1", 0.0, 0.0), now=0.0)
    assert "drone 2" in (guard.check("1", cmd("left 105"), 0.0).refusal or "")  # ends 0.55 m from it
    wall.t = 1.0
    guard.on_pose(pose("2", 0.0, 2.6, t=0.0), now=1.0)  # a pose a second old: it may be 1 m nearer
    guard.on_pose(pose("1", 0.0, 0.0, t=1.0), now=1.0)
    refusal = guard.check("1", cmd("left 105"), 1.0).refusal or ""  # ends 1.55 m from where it was
    assert "drone 2" in refusal and "it may have flown" in refusal
    assert guard.check("1", cmd("right 105"), 1.0).command is not None  # away from it: fine


def test_separation_has_a_margin_for_the_lag_of_fresh_poses() -> None:
    guard = make(GuardParams(separation_m=1.0, pose_lag_s=0.2, max_speed_mps=1.0))
    guard.on_pose(pose("2", 0.0, 2.1), now=0.0)
    guard.on_pose(pose("1", 0.0, 0.0), now=0.0)
    assert "drone 2" in (guard.check("1", cmd("left 100"), 0.0).refusal or "")  # 1.1 m: inside 1 + 0.2
    assert guard.check("1", cmd("left 80"), 0.0).command is not None  # 1.3 m


def test_rc_toward_a_stale_neighbour_is_answered_with_a_hover() -> None:
    guard = make()
    guard.on_pose(pose("2", 0.0, 1.5, stale=True), now=0.0)
    guard.on_pose(pose("1", 0.0, 0.0), now=0.0)
    verdict = guard.check("1", cmd("rc -100 0 0 0"), 0.0)  # full stick left, toward drone 2
    assert verdict.command == Command(cmd="rc", args=(0, 0, 0, 0), source="guard")
    assert "converges on drone 2" in (verdict.events[0].reason or "")


def test_a_neighbour_stale_in_the_air_counts_and_one_stale_on_the_floor_does_not() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, -1.5), now=0.0)
    guard.on_pose(pose("2", 1.5, -1.5, z=1.0, stale=True), now=0.0)  # lost while flying
    assert "drone 2" in (guard.check("1", cmd("forward 200"), 0.0).refusal or "")
    guard.on_pose(pose("2", 1.5, -1.5, z=0.0, stale=True), now=0.0)  # lost where it stands
    assert guard.check("1", cmd("forward 200"), 0.0).command is not None
    guard.on_pose(pose("2", 1.5, -1.5, z=0.0, flight_state=FlightState.STANDBY), now=0.0)
    assert guard.check("1", cmd("forward 200"), 0.0).command is not None


def test_commands_in_a_pads_frame_are_checked_for_every_heading_of_the_pad() -> None:
    def verdict(text: str, x: float = 0.0, y: float = 0.0) -> Verdict:
        guard = make()  # a fresh one each: nothing accepted before stands in the way
        guard.on_pose(pose("1", x, y), now=0.0)
        return guard.check("1", cmd(text), 0.0)

    # pad 1 lies at (1, 0): 0.5 m from it is clear whichever way its rocket points
    assert verdict("go 50 0 100 50 m1").command is not None
    # 150 cm from it may be the pillar at (2.5, 0), or the fence at x = -1 beyond the start
    refusal = verdict("go 150 0 100 50 m1").refusal or ""
    assert "go 150 0 100 50 m1" in refusal and ("pillar" in refusal or "fence" in refusal)
    # over the pad a small arc is clear at any heading; a wide one is not
    assert verdict("curve 30 30 100 0 60 100 30 m1", x=1.0).command is not None
    assert verdict("curve 150 50 100 0 150 100 30 m1").command is None
    assert verdict("jump 50 0 100 50 0 m1 m1").command is not None
    assert verdict("jump 500 0 80 50 0 m1 m1").command is None  # out of the fence
    # m-1 (the first pad seen) and m-2 (the nearest) may be any pad of the map
    assert verdict("go 50 0 100 50 m-2").command is not None
    assert verdict("go 150 0 100 50 m-1").command is None
    assert "no pad m2 of the map within 3 m" in (verdict("go 50 0 100 50 m2").refusal or "")
    assert "no pad m1 or m2 of the map within 3 m" in (verdict("jump 50 0 100 50 0 m1 m2").refusal or "")
    assert "no pad m1 of the map within 3 m" in (verdict("go 50 0 100 50 m1", x=4.5, y=2.8).refusal or "")


def test_a_move_after_a_pad_command_is_checked_from_every_place_that_one_may_end() -> None:
    guard = make()
    guard.on_pose(pose("1", -0.5, -2.0), now=0.0)
    assert guard.check("1", cmd("go 0 0 100 20 m1"), 0.0).command is not None  # ends over pad 1, (1, 0)
    refusal = guard.check("1", cmd("forward 200"), 0.0).refusal or ""  # from there: into the pillar
    assert "pillar" in refusal
    other = make()
    other.on_pose(pose("2", 1.0, 0.0), now=0.0)
    other.on_pose(pose("1", -0.5, -2.0), now=0.0)
    assert other.check("1", cmd("go 0 0 100 20 m1"), 0.0).command is None, "drone 2 is over pad 1"


def test_a_flip_toward_a_wall_is_refused() -> None:
    guard = make()
    guard.on_pose(pose("1", 0.0, 2.4), now=0.0)  # 0.6 m inside the fence's y = 3 side
    assert "fence" in (guard.check("1", cmd("flip l"), 0.0).refusal or "")
    assert guard.check("1", cmd("flip r"), 0.0).command is not None


def test_an_rc_held_with_a_hover_ends_rejected_for_its_caller() -> None:
    safety = DroneSafety(Limits(), "1")
    guard = make()
    guard.on_pose(pose("1", 0.0, 2.7), now=0.0)
    out = guarded_submit(guard, safety, "1", b'{"cmd": "rc", "args": [-100, 0, 0, 0], "token": "mine"}', 0.1)
    events = [a for a in out if isinstance(a, Event)]
    mine = [e for e in events if e.token == "mine"]
    assert [e.type for e in mine] == ["rejected"] and "held with a hover" in (mine[0].reason or "")
    assert any(e.type == "accepted" and e.cmd == "rc 0 0 0 0" for e in events)


def test_pad_commands_one_after_another_keep_one_set_of_ends_not_a_product_of_them() -> None:
    guard = make()
    guard.on_pose(pose("1", 1.0, 0.0), now=0.0)
    for _ in range(4):
        assert guard.check("1", cmd("go 0 0 100 20 m1"), 0.0).command is not None
        assert len(guard.seen["1"].intent) == 1  # over pad 1 whatever its heading and wherever it started


def test_a_pose_near_one_of_a_pad_commands_ends_does_not_end_its_intent() -> None:
    guard = make()
    guard.on_pose(pose("1", 1.5, 0.0), now=0.0)
    assert guard.check("1", cmd("go 50 0 100 50 m1"), 0.0).command is not None  # 0.5 m from pad 1, any way
    guard.on_pose(pose("1", 1.5, 0.0, t=0.1), now=0.1)  # where it stands is one of those ends
    assert "fence" in (guard.check("1", cmd("back 150"), 0.1).refusal or "")  # from (0.5, 0): x = -1
