"""A trajectory file's bytes: the one-format line the twin writes per frame is the csv module's row."""

from __future__ import annotations

import csv
import io
import random
from pathlib import Path

from common.models import FlightState
from services.twin.recording import TRAJECTORY_COLUMNS, CsvLog, TrajectoryRow, load_trajectory


def rows(n: int) -> list[TrajectoryRow]:
    rnd = random.Random(3)
    states = list(FlightState)
    return [
        TrajectoryRow(
            t=1_800_000_000.0 + rnd.uniform(0.0, 1e5),
            x=rnd.uniform(-50.0, 50.0),
            y=rnd.choice([-0.0, 0.0, rnd.uniform(-1e4, 1e4)]),
            z=rnd.uniform(-1.0, 30.0),
            yaw=rnd.uniform(-180.0, 180.0),
            vx=rnd.uniform(-5.0, 5.0),
            vy=rnd.uniform(-5.0, 5.0),
            vz=rnd.choice([0, rnd.uniform(-2.0, 2.0)]),
            flight_state=rnd.choice(states),
            battery=rnd.choice([None, rnd.randint(0, 100)]),
        )
        for _ in range(n)
    ]


def csv_module_bytes(written: list[TrajectoryRow]) -> str:
    """The file as csv.writer makes it from the documented cell formats."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(TRAJECTORY_COLUMNS)
    for r in written:
        writer.writerow(
            [
                f"{r.t:.3f}",
                f"{r.x:.4f}",
                f"{r.y:.4f}",
                f"{r.z:.4f}",
                f"{r.yaw:.2f}",
                f"{r.vx:.3f}",
                f"{r.vy:.3f}",
                f"{r.vz:.3f}",
                r.flight_state.value,
                "" if r.battery is None else str(r.battery),
            ]
        )
    return out.getvalue()


def test_the_trajectory_file_is_the_csv_modules_byte_for_byte_and_loads_back(tmp_path: Path):
    written = rows(500)
    log = CsvLog(tmp_path / "t.csv", TRAJECTORY_COLUMNS)
    for r in written:
        log.write(r)
    log.close()
    assert (tmp_path / "t.csv").read_text() == csv_module_bytes(written)
    loaded = load_trajectory(tmp_path / "t.csv")
    assert [(r.flight_state, r.battery, r.x) for r in loaded] == [
        (r.flight_state, r.battery, float(f"{r.x:.4f}")) for r in written
    ]
