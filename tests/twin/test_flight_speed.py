"""The twin's flight speed: the configured initial speed until the drone answers one (TelloAgent.csv's role)."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.config import ConfigError, load_section
from common.models import Event
from services.twin.config import TwinConfig
from services.twin.twin import DroneTwin
from tests.twin.frames import Clock

ROOT = Path(__file__).resolve().parents[2]


def make_twin(cfg: TwinConfig) -> DroneTwin:
    clock = Clock()
    return DroneTwin("1", cfg, None, wall=clock, mono=clock)


def answered(twin: DroneTwin, cmd: str, reply: str) -> None:
    twin.on_event(Event(type="answered", id="1", t=0.0, cmd=cmd, reply=reply))


def test_before_the_drone_reports_a_speed_the_twin_holds_the_configured_one():
    assert make_twin(TwinConfig()).state().speed_cm_s == 50.0
    assert make_twin(TwinConfig(speed_cm_s=30)).state().speed_cm_s == 30.0


def test_an_answered_speed_command_or_read_replaces_it():
    twin = make_twin(TwinConfig(speed_cm_s=30))
    answered(twin, "speed 80", "ok")
    assert twin.state().speed_cm_s == 80.0
    answered(twin, "speed?", "100.0")
    assert twin.state().speed_cm_s == 100.0


def test_a_refused_speed_or_an_unreadable_read_keeps_the_last_known_speed():
    twin = make_twin(TwinConfig(speed_cm_s=30))
    answered(twin, "speed 80", "error")
    answered(twin, "speed?", "unknown command")
    answered(twin, "speed?", "nan")
    twin.on_event(Event(type="failed", id="1", t=0.0, cmd="speed 90", reason="no answer"))
    answered(twin, "forward 50", "ok")
    assert twin.state().speed_cm_s == 30.0


def test_the_stack_config_sets_it_and_refuses_one_the_sdk_would(tmp_path: Path):
    assert load_section(TwinConfig, ROOT / "deploy" / "tello.toml", "twin").speed_cm_s == 50
    bad = tmp_path / "stack.toml"
    bad.write_text("[twin]\nspeed_cm_s = 150\n")
    with pytest.raises(ConfigError, match="speed_cm_s"):
        load_section(TwinConfig, bad, "twin")
