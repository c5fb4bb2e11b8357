"""State frames and a hand-cranked clock for the twin's pure tests."""

from __future__ import annotations

from dataclasses import dataclass

from common.models import StateFrame
from tests.support import messages

T0 = 1_800_000_000.0


def frame(
    t: float,
    seq: int = 0,
    *,
    yaw: int = 0,
    vgx: int = 0,
    vgy: int = 0,
    vgz: int = 0,
    agx: float = 0.0,
    agy: float = 0.0,
    h: int = 0,
    tof: int = 10,
    baro: float = 100.0,
    bat: int = 90,
    drone_id: str = "1",
) -> StateFrame:
    """A frame received at T0 + t, with the SDK's units (vg* dm/s body, vgz down, ag* 0.001 g, yaw CW deg)."""
    return messages.state_frame(
        drone_id,
        T0 + t,
        seq,
        yaw=yaw,
        vgx=vgx,
        vgy=vgy,
        vgz=vgz,
        agx=agx,
        agy=agy,
        h=h,
        tof=tof,
        baro=baro,
        bat=bat,
    )


@dataclass
class Clock:
    now: float = T0

    def __call__(self) -> float:
        return self.now
