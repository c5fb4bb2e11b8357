"""What a simulated Tello EDU's cameras see of the mission pads: which pad, and where the drone is over it.

The downward camera sees a pad lying on the floor when the drone flies
within a height band over it and the pad's centre is inside the camera's
cone (`pad_fov_deg`, full angle). Each fix carries a few cm of noise and is
now and then missed, as with the real detector. The forward camera sees
only pads standing upright, which the floor layout has none of, so
`mdirection 1` finds nothing. Detection runs at the SDK's rate: 20 Hz with
one camera, 10 Hz with both; between runs the last result holds.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from pydantic import Field

from common import sdk
from common.config import Section
from common.pads import Pad, PadLayout, PadPose


class PadParams(Section):
    """Pad detection (the layout is the shared `[pads]` section); a part of the `[sim]` section."""

    pad_min_height: float = Field(default=0.3, ge=0.0, le=5.0)  # m over the pad: the detection band
    pad_max_height: float = Field(default=1.2, gt=0.0, le=5.0)
    pad_fov_deg: float = Field(default=60.0, gt=0.0, lt=180.0)  # full angle of the downward camera's cone
    pad_noise_cm: float = Field(default=2.0, ge=0.0, le=50.0)  # 1-sigma of each coordinate of a fix
    pad_noise_deg: float = 1.0  # 1-sigma of the yaw over the pad
    pad_miss: float = Field(default=0.05, ge=0.0, le=1.0)  # probability that one detection finds nothing


@dataclass(frozen=True)
class PadFix:
    """One detection: the pad seen and the drone's pose in its frame (m, deg CCW), height in m."""

    pad: Pad
    pose: PadPose
    z: float

    def world(self) -> PadPose:
        return self.pad.to_world(self.pose)


DOWNWARD = (0, 2)  # mdirection values that use the downward camera


def rate_hz(direction: int) -> float:
    return 10.0 if direction == 2 else 20.0


class PadDetector:
    """One drone's detector: `see` runs it (at most at the SDK's rate), `last` is what it saw last."""

    def __init__(self, layout: PadLayout, params: PadParams, rng: random.Random, noise: bool = True):
        self.layout = layout
        self.p = params
        self.rng = rng
        self.noise = noise
        self.visible: list[PadFix] = []
        self.next_run = -math.inf

    def visible_pads(self, x: float, y: float, z: float, yaw: float, direction: int) -> list[PadFix]:
        """Every pad the cameras see from the true pose (m, deg CCW), nearest first, without noise."""
        p = self.p
        if direction not in DOWNWARD or not p.pad_min_height <= z <= p.pad_max_height:
            return []
        reach = z * math.tan(math.radians(p.pad_fov_deg / 2.0))
        out = []
        for pad in self.layout.layout:
            pose = pad.to_pad(x, y, yaw)
            if math.hypot(pose.x, pose.y) <= reach:
                out.append(PadFix(pad, pose, z))
        return sorted(out, key=lambda f: math.hypot(f.pose.x, f.pose.y))

    def see(self, x: float, y: float, z: float, yaw: float, direction: int, now: float) -> list[PadFix]:
        """Run the detector if it is due; return what it sees now (noisy; empty on a miss)."""
        if now < self.next_run:
            return self.visible
        self.next_run = now + 1.0 / rate_hz(direction)
        if self.noise and self.rng.random() < self.p.pad_miss:
            self.visible = []
        else:
            self.visible = [self._noisy(f) for f in self.visible_pads(x, y, z, yaw, direction)]
        return self.visible

    def reset(self) -> None:
        self.visible = []
        self.next_run = -math.inf

    def _noisy(self, fix: PadFix) -> PadFix:
        if not self.noise:
            return fix
        g, cm, deg = self.rng.gauss, self.p.pad_noise_cm / 100.0, self.p.pad_noise_deg
        pose = PadPose(fix.pose.x + g(0.0, cm), fix.pose.y + g(0.0, cm), fix.pose.yaw + g(0.0, deg))
        return PadFix(fix.pad, pose, fix.z + g(0.0, cm))


def state_fields(fix: PadFix | None, detecting: bool, pitch: float, roll: float) -> dict[str, float]:
    """The mission-pad fields of the state datagram (SDK units: cm, the Tello's clockwise yaw)."""
    if not detecting:
        return dict(sdk.PAD_OFF)
    if fix is None:
        return dict(sdk.PAD_NONE)
    return {
        "mid": int(fix.pad.id[1:]),
        "x": round(fix.pose.x * 100.0),
        "y": round(fix.pose.y * 100.0),
        "z": round(fix.z * 100.0),
        "mpry_pitch": pitch,
        "mpry_roll": roll,
        "mpry_yaw": round(-fix.pose.yaw),
    }
