"""The [teleop] config section."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from common.config import Section


class TeleopConfig(Section):
    """Pilot feel, cockpit thresholds and key overrides. Units: s, Hz, cm, deg, cm/s, deg C, %."""

    stick_rate_hz: float = Field(15.0, gt=0.0, le=50.0)  # rc commands per second while a key is held
    # Terminals send no key-up: a key counts as held until its auto-repeat falls silent this long.
    # The first repeat comes only after the terminal's repeat delay (0.25-0.66 s: X11 defaults to 660 ms), hence two values.
    hold_first_s: float = Field(0.7, gt=0.0, le=2.0)
    hold_repeat_s: float = Field(0.3, gt=0.0, le=2.0)
    speed: int = Field(50, ge=10, le=100)  # stick deflection (rc units) and step-mode speed (cm/s)
    speed_increment: int = Field(10, ge=1, le=50)
    step_cm: int = Field(50, ge=20, le=500)
    step_deg: int = Field(45, ge=1, le=360)
    step_mode: bool = False
    emergency_confirm: bool = True
    emergency_window_s: float = Field(1.0, gt=0.0, le=5.0)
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
        return self
