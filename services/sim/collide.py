"""Collisions with the map: which drones touched an obstacle or a solid wall in the last physics step.

Pure: it reads the positions before and after a step. A drone that touched
something is put back where it was before the step and stops; faster than
the crash speed, the hit ends its flight (motors off: it falls), as a real
Tello's does when a propeller guard strikes a wall at speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # shapely loads only in a process given a map
    from common.worldmap import WorldMap


@dataclass(frozen=True)
class Hit:
    index: int
    what: str  # `obstacle <id>`, `wall` or `ceiling`
    speed: float  # m/s, true speed in the step that hit
    crashed: bool


def hits(
    worldmap: WorldMap,
    positions: np.ndarray,
    speeds: np.ndarray,
    airborne: np.ndarray,
    radius: float,
    crash_speed: float,
) -> list[Hit]:
    """The drones (airborne, at `positions` (n, 3)) whose body of `radius` touches the map."""
    out: list[Hit] = []
    for i in np.flatnonzero(airborne):
        what = worldmap.hit(positions[i].tolist(), radius)
        if what is not None:
            speed = float(speeds[i])
            out.append(Hit(int(i), what, speed, speed > crash_speed))
    return out
