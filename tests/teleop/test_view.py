"""The cockpit's panel text, pure: battery grades and motor temperature colours."""

from __future__ import annotations

import time

from common.models import Event
from services.teleop.config import TeleopConfig
from services.teleop.model import Fleet
from services.teleop.view import battery, temperature
from tests.support import messages
from tests.teleop.harness import pose, state_frame


def battery_at(level: int):  # type: ignore[no-untyped-def]
    fleet = Fleet(["1"])
    fleet.on_state(state_frame("1", bat=level))
    return battery(fleet.snapshot("1"), TeleopConfig())


def test_battery_is_yellow_under_20_and_red_with_a_warning_under_10():
    assert battery_at(20).grade == "ok" and "[green" in battery_at(20).bar
    assert battery_at(19).grade == "warn" and "[yellow" in battery_at(19).bar and battery_at(19).warning == ""
    assert battery_at(10).grade == "warn"
    red = battery_at(9)
    assert red.grade == "critical" and "[red" in red.bar and red.warning == "!! BATTERY 9% - LAND NOW !!"


def test_a_battery_reading_older_than_the_state_timeout_is_shown_as_the_last_one_not_as_now():
    from services.teleop.view import battery_level

    now = [100.0]
    fleet = Fleet(["1"], clock=lambda: now[0])
    fleet.on_state(state_frame("1", bat=100))
    cfg = TeleopConfig()
    assert battery(fleet.snapshot("1"), cfg).grade == "ok" and battery_level(fleet.snapshot("1"), cfg) == 100
    now[0] += cfg.state_timeout_s + 5.0
    old = battery(fleet.snapshot("1"), cfg)
    assert old.grade == "unknown" and old.level is None and "100 %" in old.bar and "s ago" in old.bar
    assert battery_level(fleet.snapshot("1"), cfg) is None  # the header tab shows no figure


def test_no_battery_reading_is_shown_as_unknown():
    assert battery(Fleet(["1"]).snapshot("1"), TeleopConfig()).grade == "unknown"


def test_motor_temperatures_are_coloured_by_level():
    cfg = TeleopConfig(temp_warm=70, temp_hot=85)
    assert temperature(60, cfg) == "[green]60[/]"
    assert temperature(70, cfg) == "[yellow]70[/]"
    assert temperature(85, cfg) == "[red]85[/]"


def test_the_trail_keeps_the_flight_so_far_and_skips_jitter():
    fleet = Fleet(["1"], trail_limit=5)
    for x in (0.0, 0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6):
        fleet.on_pose(messages.pose("1", x=x))
    assert [p[0] for p in fleet.snapshot("1").trail] == [0.2, 0.3, 0.4, 0.5, 0.6]


def _strip(markup: str) -> str:
    from rich.text import Text

    return Text.from_markup(markup).plain


def test_the_twin_panel_shows_fence_and_obstacle_distances_coloured_by_the_nearest():
    from services.teleop.view import twin

    cfg = TeleopConfig()
    fleet = Fleet(["1"])
    near = {"fence_distance": 1.8, "obstacle_distance": 0.25, "obstacle": "pillar"}
    fleet.on_pose(pose("1").model_copy(update=near))
    panel = twin(fleet.snapshot("1"), cfg)
    assert _strip(panel).splitlines()[-1] == "fence 1.80 m   obstacle pillar 0.25 m"
    assert panel.splitlines()[-1].startswith("[red]")
    fleet.on_pose(pose("1").model_copy(update={**near, "obstacle_distance": 0.6}))
    assert twin(fleet.snapshot("1"), cfg).splitlines()[-1].startswith("[yellow]")
    fleet.on_pose(pose("1").model_copy(update={**near, "obstacle_distance": 2.0}))
    assert twin(fleet.snapshot("1"), cfg).splitlines()[-1].startswith("[green]")
    fleet.on_pose(pose("1").model_copy(update={**near, "fence_distance": -0.1, "obstacle_distance": 2.0}))
    assert "OUTSIDE the fence by 0.10 m" in twin(fleet.snapshot("1"), cfg)


def test_a_twin_without_a_map_adds_no_line():
    from services.teleop.view import twin

    fleet = Fleet(["1"])
    fleet.on_pose(pose("1"))
    lines = _strip(twin(fleet.snapshot("1"), TeleopConfig())).splitlines()
    assert len(lines) == 4 and not any("fence" in line for line in lines)


def test_guard_refusals_and_hovers_go_to_the_guard_line_other_refusals_to_rejected():
    from services.teleop.view import commands

    fleet = Fleet(["1"])
    fleet.on_event(
        Event(type="rejected", id="1", t=time.time(), cmd="forward 5000", reason="out of range 20..500")
    )
    fleet.on_event(
        Event(
            type="rejected",
            id="1",
            t=time.time(),
            cmd="forward 400",
            reason="guard: forward 400 crosses obstacle pillar",
        )
    )
    s = fleet.snapshot("1")
    assert s.rejected == ("forward 5000: out of range 20..500",)
    assert s.guard == ("refused forward 400 crosses obstacle pillar",)
    fleet.on_event(
        Event(
            type="guard",
            id="1",
            t=time.time(),
            cmd="rc 0 80 0 0",
            action="hover",
            reason="rc converges on drone 2",
        )
    )
    lines = _strip(commands(fleet.snapshot("1"))).splitlines()
    assert "rejected forward 5000: out of range 20..500" in lines
    assert "guard   hover: rc converges on drone 2 (on rc 0 80 0 0)" in lines
