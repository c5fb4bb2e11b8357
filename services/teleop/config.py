"""The [teleop] config section."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from services.teleop.pilot import PilotSettings


class TeleopConfig(PilotSettings):
    """The pilot's feel (PilotSettings), cockpit thresholds and key overrides. Units: s, deg C, %."""

    battery_warn: int = Field(20, ge=0, le=100)
    battery_critical: int = Field(10, ge=0, le=100)
    # Motor-board temperatures (templ/temph): green below temp_warm, yellow from it, red from temp_hot.
    # The thesis colours them to warn the pilot before the Tello overheats (section 6.3) but names no
    # limit, and TELLO_SDK.md names none, so these levels are the project's own: a Tello idling reads
    # about 60-65 (the SDK's sample frame: templ 61, temph 63), so 70 is warmer than idle; 85 is near
    # the hottest the project's sim reaches with the motors on (88): land and let it cool.
    temp_warm: int = Field(70, ge=0, le=150)
    temp_hot: int = Field(85, ge=0, le=150)
    # The unit of the drone's vgx/vgy/vgz (TELLO_SDK.md: the guide says cm/s, real drones behave like
    # dm/s): set it as the twin's velocity_unit, so the cockpit labels the readings as the twin reads them.
    velocity_unit: Literal["dm/s", "cm/s"] = "dm/s"
    state_timeout_s: float = Field(
        1.0, gt=0.0, le=60.0
    )  # no state frame for this long (10 Hz): "no state frames"
    status_poll_s: float = Field(0.7, gt=0.0, le=10.0)
    twin_timeout_s: float = Field(2.0, gt=0.0, le=60.0)  # no pose for this long: "no twin"
    driver_timeout_s: float = Field(3.0, gt=0.0, le=60.0)  # no driver status for this long: "no driver"
    # Fence and obstacle distances in the twin panel turn yellow below this (m), red outside the fence or
    # within the guard's default margin (0.3 m, services/driver/guard.py), where it refuses every move.
    clearance_warn_m: float = Field(0.8, ge=0.0, le=10.0)
    clearance_alarm_m: float = Field(0.3, ge=0.0, le=10.0)
    trail_points: int = Field(2000, ge=10, le=100000)
    keys: dict[str, list[str]] = Field(default_factory=dict)  # action name -> keys replacing its defaults

    @field_validator("keys")
    @classmethod
    def _keys_nonempty(cls, v: dict[str, list[str]]) -> dict[str, list[str]]:
        for action, ks in v.items():
            if not ks or any(not k for k in ks):
                raise ValueError(f"{action}: give at least one non-empty key")
        return v

    @model_validator(mode="after")
    def _ordered_levels(self) -> TeleopConfig:
        if self.battery_critical > self.battery_warn:
            raise ValueError("battery_critical must not exceed battery_warn")
        if self.temp_warm > self.temp_hot:
            raise ValueError("temp_warm must not exceed temp_hot")
        if self.clearance_alarm_m > self.clearance_warn_m:
            raise ValueError("clearance_alarm_m must not exceed clearance_warn_m")
        return self
