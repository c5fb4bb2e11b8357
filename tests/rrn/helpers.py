"""Routes and poses for the rrn tests."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from common import sdk
from common.angles import wrap_deg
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
    created: float = 1_000_000.0,
) -> Route:
    writer = RouteWriter(path, "1", created, start_state, rows[0][2])
    for t, text, pose in rows:
        writer.append(t, Command.from_text(text), pose)
    if end is not None:
        writer.finish(rows[-1][0] + 3.0, end)
    else:
        writer.close()
    return load_route(path)


def fix(
    t: float,
    x: float,
    y: float,
    z: float,
    yaw: float = 0.0,
    airborne: bool | None = None,
    stale: bool = False,
) -> Fix:
    return Fix(t, Pose4(x, y, z, yaw), z > 0.2 if airborne is None else airborne, stale)


@dataclass
class FakeDrone:
    """Flies commands perfectly, plus a fixed world-frame push per command (the drift)."""

    pose: Pose4 = Pose4(0.0, 0.0, 0.0, 0.0)
    push: tuple[float, float] = (0.0, 0.0)
    flown: list[str] = field(default_factory=list)

    def fly(self, c: Command) -> None:
        self.flown.append(c.sdk_text())
        p = self.pose
        x, y, z, heading = p.x, p.y, p.z, p.yaw
        spec = sdk.COMMANDS[c.cmd]
        if c.cmd == "takeoff":
            z = 0.8
        elif spec.direction is not None or c.cmd == "go":
            if spec.direction is not None:
                fwd, left, up = (v * int(c.args[0]) / 100 for v in spec.direction)
            else:
                fwd, left, up = (int(a) / 100 for a in c.args[:3])
            yaw = math.radians(p.yaw)
            x, y, z = (
                x + fwd * math.cos(yaw) - left * math.sin(yaw),
                y + fwd * math.sin(yaw) + left * math.cos(yaw),
                z + up,
            )
        elif spec.turn:
            heading = wrap_deg(heading + spec.turn * int(c.args[0]))
        if c.cmd not in ("stop", "speed", "rc") and z > 0.2:
            x, y = x + self.push[0], y + self.push[1]
        self.pose = Pose4(x, y, z, heading)
