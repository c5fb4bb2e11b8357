"""Property tests: corrupted recordings are reported with their line; the rest loads or nothing loads.

Files are written by the services' own writers (the twin's CsvLog, rrn's
RouteWriter), then corrupted the ways a crash, a disk or a person corrupts
them: a last line cut off, a bad number, a wrong header, random bytes.
What each loader promises (services/twin/recording.py, services/rrn/route.py):
a bad line is an error that names the file and the line, so nothing loads;
the twin's loaders skip a last line without its newline (the line a crash
cut off) and load everything before it. A cut-off line must never load as
different values.

The default suite runs a few hundred examples per property; the 10 000-example
run is `HYPOTHESIS_PROFILE=fuzz ./deploy/run_tests.sh tests/reliability -k fuzz`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from pydantic import BaseModel

from common.models import Command, FlightState
from services.rrn.route import HEADER, MAGIC, Pose4, Route, RouteError, RouteWriter, load_route
from services.twin.recording import (
    COMMAND_COLUMNS,
    TRAJECTORY_COLUMNS,
    CommandLogRow,
    CsvLog,
    RecordingFileError,
    TrajectoryRow,
    load_command_log,
    load_trajectory,
)
from tests.reliability.test_fuzz_decoding import valid_commands

BAD_NUMBERS = ["", "abc", "1.2.3", "--1", "0x1F", "1e", "12a", "\x00", "½"]
NON_FINITE = ["nan", "inf", "-inf", "1e999", "NaN", "Infinity"]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz-recordings")


def _fresh(path: Path) -> Path:
    path.unlink(missing_ok=True)
    return path


def _line_of(error: Exception, path: Path) -> int:
    """The line number an error names; fails the test if it names none."""
    match = re.match(rf"^{re.escape(str(path))}:(\d+): \S", str(error))
    assert match, f"error does not name the file and line: {error}"
    return int(match.group(1))


# ---- the twin's trajectory and command-log files ---------------------------------------------------------

finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
trajectory_rows = st.builds(
    TrajectoryRow,
    t=st.floats(1.7e9, 1.9e9),
    x=finite,
    y=finite,
    z=st.floats(-10, 100),
    yaw=st.floats(-180, 180),
    vx=st.floats(-20, 20),
    vy=st.floats(-20, 20),
    vz=st.floats(-20, 20),
    flight_state=st.sampled_from(FlightState),
    battery=st.none() | st.integers(0, 100),
)
texts = st.none() | st.text(max_size=24)
command_rows = st.builds(
    CommandLogRow,
    t=st.floats(1.7e9, 1.9e9),
    event=st.sampled_from(["cmd", "accepted", "rejected", "sent", "answered", "failed"]),
    cmd=texts,
    token=texts,
    source=texts,
    reply=texts,
    reason=texts,
    rtt_ms=st.none() | st.floats(0, 1e5),
)
NUMERIC_TRAJECTORY_COLUMNS = [c for c in TRAJECTORY_COLUMNS if c != "flight_state"]


def write_rows(path: Path, columns: tuple[str, ...], rows: Sequence[BaseModel]) -> Path:
    """A fresh CSV file at `path`, written as the twin writes its recordings."""
    log = CsvLog(_fresh(path), columns)
    for row in rows:
        log.write(row)
    log.close()
    return path


def write_trajectory(path: Path, rows: list[TrajectoryRow]) -> Path:
    return write_rows(path, TRAJECTORY_COLUMNS, rows)


def write_command_log(path: Path, rows: list[CommandLogRow]) -> Path:
    return write_rows(path, COMMAND_COLUMNS, rows)


def replace_cell(path: Path, line_index: int, column: int, value: str) -> None:
    lines = path.read_text(encoding="utf-8").split("\n")
    cells = lines[line_index].split(",")
    cells[column] = value
    lines[line_index] = ",".join(cells)
    path.write_bytes("\n".join(lines).encode("utf-8", "surrogatepass"))


@given(st.lists(trajectory_rows, min_size=1, max_size=12), st.data())
def test_fuzz_a_cut_off_last_trajectory_line_is_skipped_and_every_earlier_row_loads(workdir, rows, data):
    path = write_trajectory(workdir / "cut.csv", rows)
    whole = load_trajectory(path)
    assert len(whole) == len(rows)
    text = path.read_bytes()
    last_line = len(text.rstrip(b"\n").rsplit(b"\n", 1)[-1])
    cut = data.draw(st.integers(1, last_line + 1), label="bytes cut from the end, newline included")
    path.write_bytes(text[:-cut])
    assert load_trajectory(path) == whole[:-1]


@given(st.lists(trajectory_rows, min_size=1, max_size=12), st.data())
def test_fuzz_a_bad_number_in_a_trajectory_is_reported_with_its_line_and_nothing_loads(workdir, rows, data):
    path = write_trajectory(workdir / "bad.csv", rows)
    row = data.draw(st.integers(0, len(rows) - 1), label="row")
    column = data.draw(st.sampled_from(NUMERIC_TRAJECTORY_COLUMNS), label="column")
    value = data.draw(st.sampled_from(BAD_NUMBERS), label="bad number")
    assume(not (column == "battery" and value == ""))  # an empty battery cell is a valid "unknown"
    replace_cell(path, row + 1, TRAJECTORY_COLUMNS.index(column), value)
    with pytest.raises(RecordingFileError) as err:
        load_trajectory(path)
    assert _line_of(err.value, path) == row + 2


@given(st.lists(trajectory_rows, min_size=1, max_size=6), st.data())
def test_fuzz_a_non_finite_number_in_a_trajectory_is_reported_with_its_line(workdir, rows, data):
    """A position of NaN or infinity is no position: refusing it is the loader's job, not every reader's."""
    path = write_trajectory(workdir / "nan.csv", rows)
    row = data.draw(st.integers(0, len(rows) - 1), label="row")
    column = data.draw(st.sampled_from(["t", "x", "y", "z", "yaw", "vx", "vy", "vz"]), label="column")
    replace_cell(path, row + 1, TRAJECTORY_COLUMNS.index(column), data.draw(st.sampled_from(NON_FINITE)))
    with pytest.raises(RecordingFileError) as err:
        load_trajectory(path)
    assert _line_of(err.value, path) == row + 2


header_mutations = st.sampled_from(["drop", "swap", "rename", "add", "upper"])


def mutate_header(columns: tuple[str, ...], how: str, i: int) -> list[str]:
    cols = list(columns)
    i %= len(cols)
    if how == "drop":
        del cols[i]
    elif how == "swap":
        j = (i + 1) % len(cols)
        cols[i], cols[j] = cols[j], cols[i]
    elif how == "rename":
        cols[i] = cols[i] + "_"
    elif how == "add":
        cols.insert(i, "extra")
    else:
        cols[i] = cols[i].upper()
    return cols


@given(st.lists(trajectory_rows, max_size=5), header_mutations, st.integers(0, 20))
def test_fuzz_a_wrong_trajectory_header_is_reported_on_line_1(workdir, rows, how, i):
    path = write_trajectory(workdir / "header.csv", rows)
    lines = path.read_text().split("\n")
    lines[0] = ",".join(mutate_header(TRAJECTORY_COLUMNS, how, i))
    assume(lines[0] != ",".join(TRAJECTORY_COLUMNS))
    path.write_text("\n".join(lines))
    with pytest.raises(RecordingFileError) as err:
        load_trajectory(path)
    assert _line_of(err.value, path) == 1


@st.composite
def byte_corruptions(draw: st.DrawFn, text: bytes) -> bytes:
    out = bytearray(text)
    for _ in range(draw(st.integers(1, 4))):
        pos = draw(st.integers(0, max(len(out) - 1, 0)))
        junk = draw(st.binary(min_size=0, max_size=4))
        width = draw(st.integers(0, 3))
        out[pos : pos + width] = junk
    return bytes(out)


@given(st.lists(trajectory_rows, min_size=1, max_size=8), st.data())
def test_fuzz_random_bytes_in_a_trajectory_load_valid_rows_or_name_a_line(workdir, rows, data):
    path = write_trajectory(workdir / "bytes.csv", rows)
    corrupted = data.draw(byte_corruptions(path.read_bytes()), label="corrupted file")
    path.write_bytes(corrupted)
    try:
        loaded = load_trajectory(path)
    except RecordingFileError as err:
        if "cannot read" not in str(err):
            assert 1 <= _line_of(err, path) <= corrupted.count(b"\n") + 1
        return
    assert all(isinstance(r, TrajectoryRow) for r in loaded)
    assert len(loaded) <= corrupted.count(b"\n")


@pytest.mark.parametrize("line_index", [0, 1, 2], ids=["header", "first row", "last row"])
def test_a_carriage_return_inside_a_trajectory_line_is_reported_with_its_line(tmp_path, line_index):
    """A stray CR (found by the fuzz profile's random bytes): an error naming the line, never a csv.Error."""
    row = TrajectoryRow(t=1.8e9, x=0, y=0, z=0, yaw=0, vx=0, vy=0, vz=0, flight_state=FlightState.HOVERING)
    path = write_trajectory(tmp_path / "cr.csv", [row, row])
    lines = path.read_text().split("\n")
    lines[line_index] = lines[line_index][:3] + "\r" + lines[line_index][3:]
    path.write_text("\n".join(lines))
    with pytest.raises(RecordingFileError) as err:
        load_trajectory(path)
    assert _line_of(err.value, path) == line_index + 1


@given(st.lists(command_rows, min_size=1, max_size=10))
def test_fuzz_any_command_log_the_twin_writes_loads_back(workdir, rows):
    """Texts come from the network (tokens, reasons, replies): whatever they hold, the log stays loadable."""
    path = write_command_log(workdir / "cmdlog.csv", rows)
    loaded = load_command_log(path)
    assert [(r.event, r.t) for r in loaded] == [(r.event, pytest.approx(r.t, abs=1e-3)) for r in rows]


@given(st.lists(command_rows, min_size=1, max_size=10), st.data())
def test_fuzz_a_cut_off_last_command_log_line_is_skipped_and_every_earlier_row_loads(workdir, rows, data):
    """A crash cuts at a byte, not at a character: a cut inside a UTF-8 sequence is still just a cut line."""
    path = write_command_log(workdir / "cmdlog-cut.csv", rows)
    whole = load_command_log(path)
    text = path.read_bytes()
    last_line = len(text.rstrip(b"\n").rsplit(b"\n", 1)[-1])
    path.write_bytes(text[: -data.draw(st.integers(1, last_line + 1), label="bytes cut from the end")])
    assert load_command_log(path) == whole[:-1]


@given(st.lists(command_rows, min_size=1, max_size=10), st.data())
def test_fuzz_a_bad_time_in_a_command_log_is_reported_with_its_line_and_nothing_loads(workdir, rows, data):
    path = write_command_log(workdir / "cmdlog-bad.csv", rows)
    row = data.draw(st.integers(0, len(rows) - 1), label="row")
    replace_cell(path, row + 1, 0, data.draw(st.sampled_from(BAD_NUMBERS + NON_FINITE), label="bad time"))
    with pytest.raises(RecordingFileError) as err:
        load_command_log(path)
    assert _line_of(err.value, path) == row + 2


# ---- rrn's route files ----------------------------------------------------------------------------------

poses = st.builds(
    Pose4, x=st.floats(-50, 50), y=st.floats(-50, 50), z=st.floats(0, 10), yaw=st.floats(-179.9, 179.9)
)
flyable = valid_commands().filter(lambda c: c.cmd != "takeoff").map(lambda c: Command(cmd=c.cmd, args=c.args))


@st.composite
def routes(draw: st.DrawFn) -> tuple[list[tuple[float, Command, Pose4]], Pose4 | None]:
    commands = [Command(cmd="takeoff"), *draw(st.lists(flyable, min_size=1, max_size=8))]
    gaps = draw(st.lists(st.floats(0, 30), min_size=len(commands), max_size=len(commands)))
    times = [round(sum(gaps[: i + 1]), 3) for i in range(len(commands))]
    steps = [(t, c, draw(poses)) for t, c in zip(times, commands)]
    return steps, draw(st.none() | poses)


def write_route(path: Path, route: tuple[list[tuple[float, Command, Pose4]], Pose4 | None]) -> Route:
    steps, end = route
    writer = RouteWriter(_fresh(path), "1", 1_800_000_000.0, "ground", Pose4(0, 0, 0, 0))
    for t, command, pose in steps:
        writer.append(t, command, pose)
    if end is None:
        writer.close()
    else:
        writer.finish(steps[-1][0] + 1.0, end)
    return load_route(path)


@given(routes(), st.data())
def test_fuzz_a_cut_off_last_route_line_never_loads_as_different_values(workdir, route, data):
    """Refusing the file (naming the last line) or skipping the cut line are both safe; a changed pose is not."""
    path = workdir / "cut-route.csv"
    whole = write_route(path, route)
    text = path.read_bytes()
    last_line = len(text.rstrip(b"\n").rsplit(b"\n", 1)[-1])
    cut = data.draw(st.integers(1, last_line), label="bytes cut from the end, newline included")
    path.write_bytes(text[:-cut])
    lines = path.read_bytes().count(b"\n") + 1
    try:
        loaded = load_route(path)
    except RouteError as err:
        assert _line_of(err, path) == lines
        return
    assert loaded.steps == whole.steps[: len(loaded.steps)]
    assert loaded.end in (None, whole.end) and (loaded.end is None or loaded.steps == whole.steps)


@given(routes(), st.data())
def test_fuzz_a_bad_number_in_a_route_is_reported_with_its_line_and_nothing_is_flown(workdir, route, data):
    path = workdir / "bad-route.csv"
    whole = write_route(path, route)
    rows = len(whole.steps) + (whole.end is not None)
    row = data.draw(st.integers(0, rows - 1), label="row")
    column = data.draw(st.sampled_from([1, 3, 4, 5, 6]), label="column (t x y z yaw)")
    replace_cell(path, row + 2, column, data.draw(st.sampled_from(BAD_NUMBERS + NON_FINITE)))
    with pytest.raises(RouteError) as err:
        load_route(path)
    assert _line_of(err.value, path) == row + 3


@given(routes(), header_mutations, st.integers(0, 20), st.booleans())
def test_fuzz_a_wrong_route_header_or_metadata_is_reported_with_its_line(workdir, route, how, i, metadata):
    path = workdir / "header-route.csv"
    write_route(path, route)
    lines = path.read_text().split("\n")
    if metadata:
        lines[0] = MAGIC + lines[0][len(MAGIC) :][: i % 40]  # the metadata JSON cut short
    else:
        lines[1] = ",".join(mutate_header(tuple(HEADER.split(",")), how, i))
        assume(lines[1] != HEADER)
    path.write_text("\n".join(lines))
    with pytest.raises(RouteError) as err:
        load_route(path)
    assert _line_of(err.value, path) == (1 if metadata else 2)


@given(routes(), st.data())
def test_fuzz_random_bytes_in_a_route_load_a_valid_route_or_name_a_line(workdir, route, data):
    path = workdir / "bytes-route.csv"
    write_route(path, route)
    corrupted = data.draw(byte_corruptions(path.read_bytes()), label="corrupted file")
    path.write_bytes(corrupted)
    try:
        loaded = load_route(path)
    except RouteError as err:
        assert 1 <= _line_of(err, path) <= corrupted.count(b"\n") + 1
        return
    assert loaded.steps and all(-180 <= s.pose.yaw <= 180 for s in loaded.steps)
