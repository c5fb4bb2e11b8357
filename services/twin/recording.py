"""Recordings: a trajectory CSV and a command-log CSV per flight or per explicit start/stop.

Both files have a header row and are flushed line by line, so that a crash
loses at most the line being written. The loaders validate every row into a
typed row and raise RecordingFileError naming the file and line of a bad one.
A last line without its newline is the line a crash cut off: the loaders skip
it (and say so in the log); a bad line anywhere else is an error.
"""

from __future__ import annotations

import csv
import logging
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from common.codec import validation_reason
from common.linefile import LineFileError, complete_lines
from common.models import FlightState

log = logging.getLogger(__name__)

R = TypeVar("R", bound=BaseModel)


class RecordingFileError(ValueError):
    """A recording that cannot be read; the message names the file and the line."""


class TrajectoryRow(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    t: float  # Unix s
    x: float  # world frame, m
    y: float
    z: float
    yaw: float  # deg, CCW positive
    vx: float  # m/s
    vy: float
    vz: float
    flight_state: FlightState
    battery: int | None = None

    @field_validator("battery", mode="before")
    @classmethod
    def _empty_is_none(cls, v: object) -> object:
        return None if v == "" else v


class CommandLogRow(BaseModel):
    """A command seen on tello/<id>/cmd (event `cmd`), or an outcome of one from tello/<id>/events."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    t: float  # Unix s, when the twin saw it
    event: str  # `cmd`, or the event type: accepted, rejected, sent, answered, retried, failed, failsafe
    cmd: str | None = None  # SDK text
    token: str | None = None
    source: str | None = None
    reply: str | None = None
    reason: str | None = None
    rtt_ms: float | None = None

    @field_validator("cmd", "token", "source", "reply", "reason", "rtt_ms", mode="before")
    @classmethod
    def _empty_is_none(cls, v: object) -> object:
        return None if v == "" else v


TRAJECTORY_COLUMNS = tuple(TrajectoryRow.model_fields)
COMMAND_COLUMNS = tuple(CommandLogRow.model_fields)
_FORMATS: dict[str, str] = {
    "t": "{:.3f}",
    "yaw": "{:.2f}",
    "x": "{:.4f}",
    "y": "{:.4f}",
    "z": "{:.4f}",
    "vx": "{:.3f}",
    "vy": "{:.3f}",
    "vz": "{:.3f}",
    "rtt_ms": "{:.1f}",
}


# The trajectory row's line at once: every cell is a number or an enum value, so nothing needs the
# csv module's quoting, and one format per row instead of ten cells costs a fraction on the twin's
# per-frame path. The bytes are those of the generic path (_cell through csv.writer).
_TRAJECTORY_LINE = ",".join(_FORMATS.get(c, "{}") for c in TRAJECTORY_COLUMNS) + "\n"


def trajectory_line(row: TrajectoryRow) -> str:
    return _TRAJECTORY_LINE.format(
        row.t,
        row.x,
        row.y,
        row.z,
        row.yaw,
        row.vx,
        row.vy,
        row.vz,
        row.flight_state.value,
        "" if row.battery is None else row.battery,
    )


def _cell(name: str, value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, FlightState):
        return value.value
    if isinstance(value, float) and name in _FORMATS:
        return _FORMATS[name].format(value)
    return " ".join(str(value).split())  # one physical line per row, always


class CsvLog:
    """One CSV file with a header, flushed after every row."""

    def __init__(self, path: Path, columns: tuple[str, ...]):
        self.path = path
        self._columns = columns
        # A trajectory file's rows are all numbers and enum values: one format per row (trajectory_line).
        self._trajectory = columns == TRAJECTORY_COLUMNS
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "x", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")
        self._writer.writerow(columns)
        self._file.flush()

    def write(self, row: BaseModel) -> None:
        if self._trajectory and isinstance(row, TrajectoryRow):
            self._file.write(trajectory_line(row))
        else:
            self._writer.writerow([_cell(c, getattr(row, c)) for c in self._columns])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class Recorder:
    """The recordings of one drone: at most one open at a time, the latest kept in memory for queries."""

    def __init__(
        self, record_dir: Path, drone_id: str, memory: int = 100_000, clock: Callable[[], float] = time.time
    ):
        self._dir = record_dir / drone_id
        self._id = drone_id
        self._clock = clock
        self.points: deque[TrajectoryRow] = deque(maxlen=memory)
        self.manual = False  # started by an explicit `start`: only an explicit `stop` ends it
        self._trajectory: CsvLog | None = None
        self._commands: CsvLog | None = None
        self.file: Path | None = None  # trajectory file of the current or last recording

    @property
    def active(self) -> bool:
        return self._trajectory is not None

    def start(self, manual: bool = False) -> Path | None:
        """Open a new pair of files (closing any open ones); the trajectory file, None if it cannot be written.

        A disk that refuses the files must not stop the twin: it logs the
        error and goes on estimating and publishing without a recording.
        """
        self.stop()
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(self._clock()))
        base = self._dir / f"{self._id}-{stamp}"
        n = 1
        while Path(f"{base}-trajectory.csv").exists() or Path(f"{base}-commands.csv").exists():
            n += 1
            base = self._dir / f"{self._id}-{stamp}-{n}"
        try:
            self._trajectory = CsvLog(Path(f"{base}-trajectory.csv"), TRAJECTORY_COLUMNS)
            self._commands = CsvLog(Path(f"{base}-commands.csv"), COMMAND_COLUMNS)
        except OSError as exc:
            log.error("drone %s: cannot record to %s: %s", self._id, base, exc.strerror or exc)
            self._close_files()
            return None
        self.file = self._trajectory.path
        self.manual = manual
        self.points.clear()
        log.info("drone %s: recording to %s", self._id, self.file)
        return self.file

    def stop(self) -> Path | None:
        """Close the open recording, if any; returns its trajectory file."""
        if self._trajectory is None:
            return None
        self._close_files()
        log.info("drone %s: recording closed: %s (%d points)", self._id, self.file, len(self.points))
        return self.file

    def point(self, row: TrajectoryRow) -> None:
        if self._trajectory is not None:
            self._write(self._trajectory, row)
            self.points.append(row)

    def command(self, row: CommandLogRow) -> None:
        if self._commands is not None:
            self._write(self._commands, row)

    def _write(self, target: CsvLog, row: BaseModel) -> None:
        try:
            target.write(row)
        except OSError as exc:
            log.error("drone %s: recording %s stopped: %s", self._id, target.path, exc.strerror or exc)
            self._close_files()

    def _close_files(self) -> None:
        for f in (self._trajectory, self._commands):
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass  # closing what could not be written: nothing more to save
        self._trajectory = self._commands = None
        self.manual = False

    @property
    def command_file(self) -> Path | None:
        return None if self._commands is None else self._commands.path


def load_trajectory(path: str | Path) -> list[TrajectoryRow]:
    return _load(Path(path), TRAJECTORY_COLUMNS, TrajectoryRow)


def load_command_log(path: str | Path) -> list[CommandLogRow]:
    return _load(Path(path), COMMAND_COLUMNS, CommandLogRow)


def _load(path: Path, columns: tuple[str, ...], model: type[R]) -> list[R]:
    try:
        read = complete_lines(path)
    except LineFileError as exc:
        raise RecordingFileError(str(exc)) from None
    if not read.lines:
        raise RecordingFileError(f"{path}:1: no header row")
    header = _cells(path, 1, read.lines[0])
    if tuple(header) != columns:
        raise RecordingFileError(f"{path}:1: header must be {','.join(columns)}, got {','.join(header)}")
    rows: list[R] = []
    for lineno, line in enumerate(read.lines[1:], start=2):
        cells = _cells(path, lineno, line)
        if len(cells) != len(columns):
            raise RecordingFileError(f"{path}:{lineno}: expected {len(columns)} fields, got {len(cells)}")
        try:
            rows.append(model.model_validate(dict(zip(columns, cells))))
        except ValidationError as exc:
            raise RecordingFileError(f"{path}:{lineno}: {validation_reason(exc)}") from None
    return rows


def _cells(path: Path, lineno: int, line: str) -> list[str]:
    try:
        return next(csv.reader([line]), [])
    except csv.Error as exc:
        raise RecordingFileError(f"{path}:{lineno}: not a CSV row ({exc})") from None
