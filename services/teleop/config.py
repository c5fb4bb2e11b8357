"""The [teleop] config section."""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from services.teleop.pilot import PilotSettings


class TeleopConfig(PilotSettings):
    """The pilot's feel (PilotSettings), cockpit thresholds and key overrides. Units: s, deg C, %."""

    battery_warn: int = Field(20, ge=0, le=100)
    battery_critical: int = Field(10, ge=0, le=100)
    temp_warm: int = Field(70, ge=0, le=150)
    temp_hot: int = Field(85, ge=0, le=150)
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
