"""Routes and poses for the rrn tests."""

from __future__ import annotations

from pathlib import Path

from common.models import Command
from services.rrn.repeat import Fix
from services.rrn.route import Pose4, Route, RouteWriter, StartState, load_route

L_ROUTE: list[tuple[float, str, Pose4]] = [
    (0.0, "takeoff", Pose4(0.0, 0.0, 0.0, 0.0)),
    (5.0, "forward 50", Pose4(0.0, 0.0, 0.8, 0.0)),
    (8.0, "cw 90", Pose4(0.5, 0.0, 0.8, 0.0)),
    (11.0, "forward 50", Pose4(0.5, 0.0, 0.8, -90.0)),
]
L_END = Pose4(0.5, -0.5, 0.8, -90.0)


def write_route(
    path: Path,
    rows: list[tuple[float, str, Pose4]] = L_ROUTE,
    end: Pose4 | None = L_END,
    start_state: StartState = "ground",
) -> Route:
    writer = RouteWriter(path, "1", 1_000_000.0, start_state, rows[0][2])
    for t, text, pose in rows:
        writer.append(t, Command.from_text(text), pose)
    if end is not None:
        writer.finish(rows[-1][0] + 3.0, end)
    else:
        writer.close()
    return load_route(path)


def fix(t: float, x: float, y: float, z: float, yaw: float = 0.0, airborne: bool | None = None, stale: bool = False) -> Fix:
    return Fix(t, Pose4(x, y, z, yaw), z > 0.2 if airborne is None else airborne, stale)
