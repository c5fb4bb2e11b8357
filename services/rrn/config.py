"""The `[rrn]` config section."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from common.config import Section
from services.rrn.repeat import Settings


class RrnConfig(Section):
    validation_radius: float = Field(0.3, gt=0.0, le=5.0)  # m: a repeat aborts to a hover beyond it
    routes_dir: Path = Path("routes")  # route files go to <routes_dir>/<id>/<name>.csv
    mode: Literal["open", "closed"] = "closed"  # default repeat mode
    correction_speed: int = Field(60, ge=10, le=100)  # cm/s of closed-loop `go` corrections
    move_speed: int = Field(100, ge=10, le=100)  # cm/s of converted moves when the route sets no `speed`
    max_corrections: int = Field(2, ge=0, le=10)  # closed-loop corrections per step
    settle_s: float = Field(0.4, ge=0.0, le=5.0)  # wait after each answer before the next check
    pose_max_age_s: float = Field(1.0, gt=0.0, le=10.0)  # older twin poses count as stale
    outcome_timeout_s: float = Field(30.0, gt=0.0, le=300.0)  # no answer within it: abort
    hold_tolerance: float = Field(
        0.05, ge=0.0, le=1.0
    )  # m: the closed-loop stick hold ends this close (0: none)
    hold_timeout_s: float = Field(4.0, ge=0.0, le=30.0)
    hold_gain: float = Field(1.2, gt=0.0, le=5.0)  # 1/s: stick velocity per metre of error
    hold_max_speed: float = Field(0.3, gt=0.0, le=1.0)  # m/s
    tick_s: float = Field(0.05, gt=0.0, le=1.0)  # how often a repeat checks its clock
    status_period_s: float = Field(1.0, gt=0.0, le=60.0)  # status is also re-published this often

    def settings(self) -> Settings:
        return Settings(
            validation_radius=self.validation_radius,
            correction_speed=self.correction_speed,
            move_speed=self.move_speed,
            max_corrections=self.max_corrections,
            settle_s=self.settle_s,
            pose_max_age_s=self.pose_max_age_s,
            outcome_timeout_s=self.outcome_timeout_s,
            hold_tolerance=self.hold_tolerance,
            hold_timeout_s=self.hold_timeout_s,
            hold_gain=self.hold_gain,
            hold_max_speed=self.hold_max_speed,
        )
