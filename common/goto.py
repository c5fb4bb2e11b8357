"""Flying to a point with `go`: a world-frame offset in the drone's body frame, as the legs the SDK accepts.

For the services that steer a drone to a pose they know from the twin: mission
(formation steps) and rrn (closed-loop corrections). The body frame is the
SDK's for `go`: x forward, y left, z up, in cm; yaw is the world's (REP-103,
counter-clockwise from +x).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from common.models import Command

GO_MIN_CM = 20  # the SDK refuses a `go` with every axis within 20 cm
GO_MAX_CM = 500  # and one with an axis beyond 500 cm


def body_cm(dx: float, dy: float, dz: float, yaw_deg: float) -> tuple[float, float, float]:
    """The world-frame offset (dx, dy, dz) in m, in the body frame of a drone at yaw `yaw_deg`, in cm."""
    yaw = math.radians(yaw_deg)
    return (
        100.0 * (math.cos(yaw) * dx + math.sin(yaw) * dy),
        100.0 * (-math.sin(yaw) * dx + math.cos(yaw) * dy),
        100.0 * dz,
    )


def go_legs(offset_cm: Sequence[float], speed: int, source: str) -> list[Command]:
    """The `go` commands that fly the body-frame offset `offset_cm`: none when every axis is within the
    SDK's 20 cm; equal legs (each rounded so that they add up to the offset) when an axis is beyond 500 cm."""
    if all(abs(round(v)) <= GO_MIN_CM for v in offset_cm):
        return []
    legs = math.ceil(max(abs(v) for v in offset_cm) / GO_MAX_CM)
    out: list[Command] = []
    for k in range(legs):
        leg = [round(v * (k + 1) / legs) - round(v * k / legs) for v in offset_cm]
        out.append(Command(cmd="go", args=(*leg, speed), source=source))
    return out
