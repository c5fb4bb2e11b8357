"""Mission pads on the floor: the layout that the sim and the twin both read, and each pad's frame.

A pad's frame is the SDK's: origin at the pad's centre, x along its printed
rocket, y to the rocket's left, z up. The layout places each pad in the
world frame (REP-103: x forward, y left, z up; metres; the pad's `yaw` is
the rocket's direction, degrees counter-clockwise from world x). One config
section `[pads]` holds it:

    [[pads.layout]]
    id = "m1"
    x = 1.0
    y = 0.0
    yaw = 0.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from pydantic import Field, model_validator

from common.config import Section

PadId = Literal["m1", "m2", "m3", "m4", "m5", "m6", "m7", "m8"]


def wrap_deg(a: float) -> float:
    """An angle in -180..180 degrees."""
    return (a + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class PadPose:
    """A pose in one pad's frame: metres and degrees counter-clockwise from the rocket."""

    x: float
    y: float
    yaw: float


class Pad(Section):
    id: PadId
    x: float = Field(ge=-1000.0, le=1000.0)  # m, world frame
    y: float = Field(ge=-1000.0, le=1000.0)
    yaw: float = Field(default=0.0, ge=-360.0, le=360.0)  # deg CCW of the rocket from world x

    def to_pad(self, x: float, y: float, yaw: float) -> PadPose:
        """A world pose (m, deg CCW) in this pad's frame."""
        c, s = math.cos(math.radians(self.yaw)), math.sin(math.radians(self.yaw))
        dx, dy = x - self.x, y - self.y
        return PadPose(c * dx + s * dy, -s * dx + c * dy, wrap_deg(yaw - self.yaw))

    def to_world(self, pose: PadPose) -> PadPose:
        """A pose in this pad's frame back in the world frame."""
        c, s = math.cos(math.radians(self.yaw)), math.sin(math.radians(self.yaw))
        return PadPose(
            self.x + c * pose.x - s * pose.y, self.y + s * pose.x + c * pose.y, wrap_deg(pose.yaw + self.yaw)
        )


# The default room: four pads in a 1 m square, m1 under the take-off spot with its rocket along x.
DEFAULT_LAYOUT = (
    Pad(id="m1", x=0.0, y=0.0, yaw=0.0),
    Pad(id="m2", x=1.0, y=0.0, yaw=0.0),
    Pad(id="m3", x=1.0, y=1.0, yaw=90.0),
    Pad(id="m4", x=0.0, y=1.0, yaw=180.0),
)


class PadLayout(Section):
    """`[pads]`: where the mission pads lie (`layout = []`: none)."""

    layout: tuple[Pad, ...] = DEFAULT_LAYOUT

    @model_validator(mode="after")
    def _one_place_per_pad(self) -> PadLayout:
        ids = [p.id for p in self.layout]
        twice = sorted({i for i in ids if ids.count(i) > 1})
        if twice:
            raise ValueError(f"pad(s) {', '.join(twice)} laid twice: each id names one pad")
        return self

    def get(self, pad_id: str) -> Pad | None:
        return next((p for p in self.layout if p.id == pad_id), None)
