"""What a pilot reads (common.readout): pad fields, fence and obstacle distances, the guard's decisions."""

from __future__ import annotations

import time

from common import readout
from common.models import Event, FlightState, Pose, StateFrame
from tests.teleop.harness import pose, state_frame


def at(fence: float | None, obstacle: float | None = None, name: str | None = None) -> Pose:
    return pose("1").model_copy(
        update={"fence_distance": fence, "obstacle_distance": obstacle, "obstacle": name}
    )


def over_pad(mid: int, x: int = -200, y: int = -200, z: int = -200) -> StateFrame:
    mpry = (1, -2, -15) if mid > 0 else None
    return state_frame("1").model_copy(update={"mid": mid, "pad_x": x, "pad_y": y, "pad_z": z, "mpry": mpry})


def event(type_: str, **fields: object) -> Event:
    return Event.model_validate({"type": type_, "id": "1", "t": time.time(), **fields})


def test_pad_fields_say_which_pad_and_where_over_it():
    assert readout.pad(over_pad(3, 12, -4, 81)) == "over pad m3   x +12   y -4   z +81 cm   mpry +1° -2° -15°"
    assert readout.pad(over_pad(-1, -100, -100, -100)) == "mid -1: no pad in view"
    assert readout.pad(over_pad(-2)) == "mid -2: pad detection off (mon turns it on)"
    assert readout.pad(state_frame("1")) is None  # not an EDU: no pad fields at all


def test_fence_and_obstacle_distances_inside_outside_and_without_a_map():
    assert readout.surroundings(at(1.234, 0.456, "pillar")) == "fence 1.23 m   obstacle pillar 0.46 m"
    assert (
        readout.surroundings(at(-0.2, 1.0, "pillar"))
        == "OUTSIDE the fence by 0.20 m   obstacle pillar 1.00 m"
    )
    assert readout.surroundings(at(0.5, 0.0, "table")) == "fence 0.50 m   INSIDE obstacle table"
    assert readout.surroundings(at(2.0)) == "fence 2.00 m"  # a map without obstacles
    assert readout.surroundings(at(None)) is None
    assert readout.clearance(at(1.2, 0.4, "pillar")) == 0.4
    assert readout.clearance(at(-0.1, 0.4, "pillar")) == -0.1


def test_guard_refusals_and_interventions_are_lines_and_other_events_are_not():
    refused = event(
        "rejected",
        cmd="forward 400",
        reason="guard: forward 400 crosses obstacle pillar (margin 0.3 m) on leg 1",
    )
    assert readout.guard(refused) == "refused forward 400 crosses obstacle pillar (margin 0.3 m) on leg 1"
    stale = event(
        "rejected", cmd="up 50", reason="guard: no fresh twin pose of drone 1 (stale_policy refuse)"
    )
    assert readout.guard(stale) == "refused up 50: no fresh twin pose of drone 1 (stale_policy refuse)"
    hover = event(
        "guard", cmd="rc 0 80 0 0", action="hover", reason="rc leaves the fence on leg 1 within 1 s"
    )
    assert readout.guard(hover) == "hover: rc leaves the fence on leg 1 within 1 s (on rc 0 80 0 0)"
    assert readout.guard(event("guard", action="land", reason="outside the fence by 0.12 m")) == (
        "land: outside the fence by 0.12 m"
    )
    assert readout.guard(event("guard", cmd="up 20", reason="no fresh twin pose: passed unchecked")) == (
        "warning: no fresh twin pose: passed unchecked (on up 20)"
    )
    assert readout.guard(event("rejected", cmd="forward 5000", reason="out of range 20..500")) is None
    assert readout.guard(event("answered", cmd="forward 50", reply="ok")) is None


def test_the_status_line_has_the_twin_the_map_and_the_pad():
    line = readout.status("1", over_pad(1, 5, 6, 80), at(1.5, 0.7, "pillar").model_copy(update={"x": 1.0}))
    assert line == (
        "drone 1   |   Hovering   x +1.00  y +0.00  z +0.80 m   yaw +0°   |   fence 1.50 m   obstacle pillar 0.70 m"
        "   |   bat 80 %   |   over pad m1   x +5   y +6   z +80 cm   mpry +1° -2° -15°"
    )
    stale = pose("2", state=FlightState.STANDBY).model_copy(update={"stale": True})
    assert readout.status("2", None, stale) == (
        "drone 2   |   Standby STALE   x +0.00  y +0.00  z +0.80 m   yaw +0°   |   no map   |   no state frame"
    )
    assert (
        readout.status("3", state_frame("3"), None)
        == "drone 3   |   no twin pose   |   bat 80 %   |   no pad fields"
    )
