"""Mission files: the examples load; a bad step or field is refused with the step and the field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.client import run as cli
from common.missionfile import MissionError, load_mission, parse_mission, run_payload
from services.mission.control import ControlError, parse_control
from services.mission.plan import GoTo, Hover, Send, plan_of
from tests.support import ROOT

EXAMPLES = ROOT / "deploy" / "missions"


def test_the_examples_load_and_plan_a_takeoff_their_steps_and_a_landing():
    three = plan_of(load_mission(EXAMPLES / "three.toml"))
    assert [s.name for s in three] == ["takeoff", "step 1", "step 2", "step 3", "land"]
    assert three[3].at == 20.0 and three[1].at is None
    assert three[2].actions["1"] == Hover(2.0)
    step1 = three[1].actions["3"]
    assert isinstance(step1, Send) and [c.sdk_text() for c in step1.commands] == ["up 50"]
    formation = plan_of(load_mission(EXAMPLES / "line-to-triangle.toml"))
    assert [s.name for s in formation] == [
        "takeoff",
        "formation line",
        "formation rows",
        "formation triangle",
        "land",
    ]
    assert formation[3].actions["3"] == GoTo((4.0, 0.0, 1.0), 50)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "m.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "m"\n[drones]\n2 = ["forward 50", "up 30", "forward 5000"]\n', "drones.2 step 3: "),
        ('name = "m"\n[drones]\n1 = ["takeoff"]\n', "drones.1 step 1: 'takeoff' is not a mission step"),
        ('name = "m"\n[drones]\n1 = ["hover 99"]\n', "drones.1 step 1: hover: seconds 99 out of range 0..60"),
        ('name = "m"\n[drones]\n1 = ["fly away"]\n', "drones.1 step 1: "),
        (
            'name = "m"\nat = { 2 = 5.0 }\n[drones]\n1 = ["up 30"]\n',
            "at.2: no step 2 (the longest sequence has 1)",
        ),
        (
            'name = "m"\nat = { 1 = 5.0, 2 = 4.0 }\n[drones]\n1 = ["up 30", "up 30"]\n',
            "at.2: 4 s is not after at.1",
        ),
        ('name = "m"\n', "give exactly one of `drones`"),
        ('name = "m"\nspeed = 500\n[drones]\n1 = ["up 30"]\n', "speed: "),
        ('name = "m"\nextra = 1\n[drones]\n1 = ["up 30"]\n', "extra: Extra inputs are not permitted"),
        (
            'name = "m"\n[[formation]]\npositions = { 1 = [0, 0, 1], 2 = [3, 0, 1] }\n'
            '[[formation]]\nname = "b"\npositions = { 1 = [0, 0, 1], 3 = [3, 0, 1] }\n',
            "formation 2 (b): positions must name the drones of formation 1",
        ),
        (
            'name = "m"\nseparation = 1.0\n[[formation]]\nname = "tight"\n'
            "positions = { 1 = [0, 0, 1], 2 = [0.5, 0, 1] }\n",
            "formation 1 (tight): drones 1 and 2 are 0.50 m apart, under the separation 1 m",
        ),
        (
            'name = "m"\n[[formation]]\npositions = { 1 = [0, 0, 1], 2 = [3, 0, "x"] }\n',
            "formation 1.positions.2[2]: ",
        ),
        (
            'name = "m"\n[[formation]]\npositions = { 1 = [0, 0, 0.1] }\n',
            "positions.1: z = 0.1 m is not in the air",
        ),
        ('name = "m"\n[drones]\n"a/b" = ["up 30"]\n', "invalid drone id 'a/b'"),
        (
            'name = "m"\nat = { 1 = inf }\n[drones]\n1 = ["forward 50"]\n',
            "at.1: Input should be a finite number",
        ),
        (
            'name = "m"\nat = { 1 = -5.0 }\n[drones]\n1 = ["forward 50"]\n',
            "at.1: Input should be greater than",
        ),
        ("name = [", "not TOML"),
    ],
)
def test_a_bad_mission_is_refused_with_the_step_and_field_named(tmp_path: Path, text: str, message: str):
    path = write(tmp_path, text)
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    assert str(exc.value).startswith(f"mission {path}: ")
    assert message in str(exc.value)


def test_control_runs_a_mission_given_as_json_and_aborts_as_text_or_json():
    mission = load_mission(EXAMPLES / "three.toml")
    control = parse_control(run_payload(mission))
    assert control.action == "run" and control.mission == mission
    assert parse_control(b"abort").action == "abort"
    assert parse_control(b'{"action": "abort"}').action == "abort"
    for bad, message in [
        (b"fly", "unknown control 'fly'"),
        (b'{"action": "run"}', "mission: "),
        (b'{"action": "run", "mission": {"name": "x", "drones": {"1": ["land"]}}}', "drones.1 step 1"),
        (b'{"action": "go"}', "action must be run or abort"),
        (b"\xff", "not UTF-8"),
    ]:
        with pytest.raises(ControlError) as exc:
            parse_control(bad)
        assert message in str(exc.value)


def test_a_mission_given_as_data_names_its_source():
    with pytest.raises(MissionError, match=r"^control: drones.1 step 1: "):
        parse_mission({"name": "x", "drones": {"1": ["forward 1"]}}, "control")


def test_tello_cli_refuses_a_bad_mission_file_before_connecting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, 'name = "m"\n[drones]\n1 = ["forward 5000"]\n')
    # No router listens on this port: the file is refused before any connection is tried.
    with pytest.raises(SystemExit) as exc:
        cli(["--zenoh", "tcp/127.0.0.1:9", "mission", "run", str(path)])
    assert exc.value.code == 2
    assert f"error: mission {path}: drones.1 step 1: " in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli(["--zenoh", "tcp/127.0.0.1:9", "mission", "run"])
    assert "mission run: give the mission FILE" in capsys.readouterr().err


def test_a_mission_file_that_is_not_text_is_named_in_the_error(tmp_path: Path):
    path = tmp_path / "m.toml"
    path.write_bytes(b'name = "m"\n\xff\xfe')
    with pytest.raises(MissionError, match=rf"mission {path}: not UTF-8 text \(byte 11\)"):
        load_mission(path)
