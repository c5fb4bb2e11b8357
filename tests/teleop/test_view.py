"""The cockpit's panel text, pure: battery grades and motor temperature colours."""

from __future__ import annotations

import time

from common.models import FlightState, Pose
from services.teleop.config import TeleopConfig
from services.teleop.model import Fleet
from services.teleop.view import battery, temperature
from tests.teleop.harness import state_frame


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
        fleet.on_pose(
            Pose(
                id="1",
                t=time.time(),
                x=x,
                y=0.0,
                z=0.8,
                yaw=0.0,
                vx=0.0,
                vy=0.0,
                vz=0.0,
                flight_state=FlightState.HOVERING,
                stale=False,
            )
        )
    assert [p[0] for p in fleet.snapshot("1").trail] == [0.2, 0.3, 0.4, 0.5, 0.6]
