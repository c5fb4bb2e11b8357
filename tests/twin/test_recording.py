from pathlib import Path

import pytest

from common.codec import decode_command
from common.models import Command, Event, FlightState
from services.twin.config import TwinConfig
from services.twin.recording import (
    COMMAND_COLUMNS,
    TRAJECTORY_COLUMNS,
    CommandLogRow,
    Recorder,
    RecordingFileError,
    TrajectoryRow,
    load_command_log,
    load_trajectory,
)
from services.twin.twin import DroneTwin
from tests.support import run_module
from tests.twin.frames import T0, Clock, frame

ROW = TrajectoryRow(
    t=T0,
    x=1.0,
    y=-0.5,
    z=0.8,
    yaw=-90.0,
    vx=0.5,
    vy=0.0,
    vz=0.0,
    flight_state=FlightState.MOVING_FORWARDS,
    battery=87,
)


def test_rows_are_on_disk_as_soon_as_written_and_load_back_typed(tmp_path: Path):
    rec = Recorder(tmp_path, "1", clock=lambda: T0)
    path = rec.start()
    rec.point(ROW)
    rec.command(CommandLogRow(t=T0, event="cmd", cmd="forward 50", token="7", source="teleop"))
    # Still open: a crash now must not lose these rows.
    assert path.read_text().splitlines()[0] == ",".join(TRAJECTORY_COLUMNS)
    [row] = load_trajectory(path)
    assert row == ROW  # every field back, with its type
    [cmd] = load_command_log(rec.command_file)
    assert (cmd.event, cmd.cmd, cmd.token, cmd.source, cmd.reply) == (
        "cmd",
        "forward 50",
        "7",
        "teleop",
        None,
    )
    assert rec.stop() == path
    assert not rec.active


def test_a_bad_row_is_named_by_file_and_line(tmp_path: Path):
    path = tmp_path / "t.csv"
    good = "1800000000.000,0,0,0,0,0,0,0,Hovering,90"
    path.write_text(
        ",".join(TRAJECTORY_COLUMNS) + "\n" + good + "\n" + good.replace("Hovering", "Dancing") + "\n"
    )
    with pytest.raises(RecordingFileError, match=rf"{path}:3: flight_state"):
        load_trajectory(path)
    path.write_text(",".join(TRAJECTORY_COLUMNS) + "\n" + good + "\n1800000000.1,0,0\n" + good + "\n")
    with pytest.raises(RecordingFileError, match=rf"{path}:3: expected 10 fields, got 3"):
        load_trajectory(path)


def test_a_wrong_header_or_an_empty_file_is_an_error(tmp_path: Path):
    path = tmp_path / "t.csv"
    path.write_text("t,x,y\n")
    with pytest.raises(RecordingFileError, match=rf"{path}:1: header"):
        load_trajectory(path)
    path.write_text("")
    with pytest.raises(RecordingFileError, match=rf"{path}:1: no header"):
        load_command_log(path)


def test_a_last_line_cut_off_by_a_crash_is_skipped(tmp_path: Path):
    path = tmp_path / "t.csv"
    good = "1800000000.000,0,0,0,0,0,0,0,Hovering,90"
    path.write_text(",".join(TRAJECTORY_COLUMNS) + "\n" + good + "\n" + good[:15])
    assert len(load_trajectory(path)) == 1


def test_empty_battery_and_optional_log_cells_load_as_none(tmp_path: Path):
    rec = Recorder(tmp_path, "1", clock=lambda: T0)
    rec.start()
    rec.point(ROW.model_copy(update={"battery": None}))
    rec.command(CommandLogRow(t=T0, event="answered", cmd="takeoff", reply="ok", rtt_ms=812.31))
    [row] = load_trajectory(rec.file)
    [log] = load_command_log(rec.command_file)
    assert row.battery is None
    assert (log.reply, log.rtt_ms, log.token) == ("ok", 812.3, None)
    assert open(rec.command_file).readline().strip() == ",".join(COMMAND_COLUMNS)


class Flown:
    def __init__(self, tmp_path: Path):
        self.clock = Clock()
        self.rec = Recorder(tmp_path, "1", clock=self.clock)
        self.twin = DroneTwin("1", TwinConfig(), self.rec, wall=self.clock, mono=self.clock)
        self.t = 0.0
        self.events: list[Event] = []

    def frames(self, n: int, **fields: object) -> None:
        for _ in range(n):
            self.t += 0.1
            self.clock.now = T0 + self.t
            _, events = self.twin.on_frame(frame(self.t, **fields))  # type: ignore[arg-type]
            self.events += events

    def cmd(self, text: str) -> None:
        self.events += self.twin.on_command(Command.from_text(text, source="teleop", token=3))

    def outcome(self, kind: str, text: str, **fields: object) -> None:
        self.events += self.twin.on_event(
            Event.model_validate({"type": kind, "id": "1", "t": self.clock.now, "cmd": text, **fields})
        )


def test_a_flight_from_takeoff_to_landing_is_one_pair_of_files(tmp_path: Path):
    f = Flown(tmp_path)
    f.frames(5)
    f.cmd("takeoff")
    f.outcome("sent", "takeoff")
    f.frames(10, vgz=-6, h=50, tof=60, baro=100.5)
    f.outcome("answered", "takeoff", reply="ok", rtt_ms=1500.0)
    f.frames(10, h=80, tof=90, baro=100.8)
    f.cmd("land")
    f.frames(10, vgz=5, h=30, tof=40, baro=100.3)
    f.frames(10, h=0, tof=10)
    f.frames(5)
    assert [(e.type, e.action) for e in f.events] == [("recording", "start"), ("recording", "stop")]
    trajectory = load_trajectory(f.rec.file)
    assert len(trajectory) == 30 + 2  # from take-off until the frame that saw it down and still
    assert trajectory[0].flight_state is FlightState.TAKING_OFF
    assert trajectory[-1].flight_state is FlightState.STANDBY
    log = load_command_log(f.rec.file.with_name(f.rec.file.name.replace("trajectory", "commands")))
    assert [(r.event, r.cmd) for r in log] == [
        ("cmd", "takeoff"),
        ("sent", "takeoff"),
        ("answered", "takeoff"),
        ("cmd", "land"),
    ]
    assert log[0].token == "3" and log[0].source == "teleop"
    assert len(list(tmp_path.rglob("*.csv"))) == 2


def test_explicit_start_and_stop_make_a_recording_that_landing_does_not_end(tmp_path: Path):
    f = Flown(tmp_path)
    f.events += f.twin.on_record("start")
    f.frames(3)
    f.cmd("takeoff")
    f.frames(10, vgz=-6, h=50, tof=60, baro=100.5)
    f.cmd("land")
    f.frames(10, h=0, tof=10)
    assert f.twin.state().recording is not None
    f.events += f.twin.on_record("stop")
    assert [(e.type, e.action) for e in f.events] == [("recording", "start"), ("recording", "stop")]
    assert len(load_trajectory(f.rec.file)) == 23
    assert [p.t for p in f.twin.trajectory(last=5).points] == [r.t for r in load_trajectory(f.rec.file)[-5:]]
    assert not f.twin.trajectory().active


def test_an_undecodable_command_is_logged_with_the_reason(tmp_path: Path):
    f = Flown(tmp_path)
    f.twin.on_record("start")
    f.twin.on_command(decode_command(b"forward 5000"))
    [row] = load_command_log(f.rec.command_file)
    assert row.event == "cmd" and row.cmd is None and "out of range" in (row.reason or "")


def test_a_non_finite_number_is_a_bad_row(tmp_path: Path):
    path = tmp_path / "t.csv"
    path.write_text(",".join(TRAJECTORY_COLUMNS) + "\n1800000000.000,nan,0,0,0,0,0,0,Hovering,90\n")
    with pytest.raises(RecordingFileError, match=rf"{path}:2: x"):
        load_trajectory(path)


def test_a_last_line_cut_inside_a_character_is_skipped_too(tmp_path: Path):
    rec = Recorder(tmp_path, "1", clock=lambda: T0)
    rec.start()
    rec.command(CommandLogRow(t=T0, event="cmd", cmd="takeoff"))
    rec.command(CommandLogRow(t=T0, event="rejected", cmd="takeoff", reason="batterie épuisée"))
    path = rec.command_file
    rec.stop()
    data = path.read_bytes()
    path.write_bytes(data[: data.index("é".encode()) + 1])
    assert [r.event for r in load_command_log(path)] == ["cmd"]


def test_a_recording_that_cannot_be_written_does_not_stop_the_twin(tmp_path: Path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    clock = Clock()
    twin = DroneTwin("1", TwinConfig(), Recorder(blocker, "1", clock=clock), wall=clock, mono=clock)
    assert [e.type for e in twin.on_record("start")] == ["info"]
    twin.on_command(Command.from_text("takeoff"))
    clock.now = T0 + 0.1
    pose, events = twin.on_frame(frame(0.1, vgz=-5, h=20, tof=30, baro=100.2))
    assert pose.flight_state is FlightState.TAKING_OFF and events == []
    assert twin.state().recording is None


def test_the_twin_refuses_a_record_dir_it_cannot_create(tmp_path: Path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    done = run_module("services.twin", "--record-dir", str(blocker / "rec"), "--zenoh", "tcp/127.0.0.1:9")
    assert done.returncode == 2
    assert done.stderr.startswith(f"error: record_dir {blocker / 'rec'}: cannot create it")
