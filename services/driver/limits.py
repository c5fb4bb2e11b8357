"""`Limits`: the safety core's parameters, the part of `[driver]` that the core reads.

A pydantic section, so that each default and range is stated once: the
driver's config section (`DriverConfig`) inherits these fields, and the core
takes the section itself, with no copy in between.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from common.config import Section
from common.timeouts import DEFAULT_TIMES, DEFAULT_TRIES, AnswerTimes


class Limits(Section):
    """Pacing, timeouts, retries and fail-safe timers of one drone's safety core."""

    pacing_s: float = Field(0.1, ge=0.02, le=5.0)  # at most one datagram per interval
    # Sends of a command harmless to repeat (sdk `repeatable`), and of the probe that follows a
    # command that is not (a move): that many unanswered and the link is lost.
    tries: int = Field(DEFAULT_TRIES, ge=1, le=10)
    # How long each try waits for its answer (common/timeouts.py has the rule and the defaults).
    timeout_short_s: float = Field(DEFAULT_TIMES.short_s, gt=0.0, le=30.0)  # reads and simple commands
    timeout_takeoff_land_s: float = Field(DEFAULT_TIMES.takeoff_land_s, gt=0.0, le=60.0)
    timeout_move_s: float = Field(DEFAULT_TIMES.move_s, gt=0.0, le=60.0)  # plus distance / speed
    move_speed_cm_s: float = Field(50.0, ge=10.0, le=100.0)  # assumed until `speed x` is answered
    rotate_deg_s: float = Field(DEFAULT_TIMES.rotate_deg_s, gt=0.0, le=360.0)
    throw_window_s: float = Field(DEFAULT_TIMES.throw_window_s, gt=0.0, le=60.0)
    pad_reach_cm: float = Field(DEFAULT_TIMES.pad_reach_cm, ge=0.0, le=1000.0)
    allow_network_change: bool = False  # forward `wifi` and `ap`, which change how the drone is reached
    queue_max: int = Field(32, ge=1, le=1000)
    battery_warn: int = Field(10, ge=0, le=100)  # warnings below this %
    battery_critical: int = Field(5, ge=0, le=100)  # land below this %
    grace_s: float = Field(5.0, ge=0.0, le=120.0)  # hover this long before landing when control is lost
    idle_limit_s: float = Field(60.0, gt=0.0, le=3600.0)  # no controller and no command: hover, then land
    keepalive_s: float = Field(5.0, gt=0.0, le=14.0)  # below the drone's own 15 s watchdog
    keepalive_cmd: Literal["battery?", "command", "rc 0 0 0 0"] = "battery?"
    land_repeat_s: float = Field(1.0, gt=0.0, le=10.0)  # interval of repeated fail-safe landings
    gone_s: float = Field(20.0, gt=0.0, le=600.0)  # nothing heard this long: stop landing, reconnect
    connect_retry_s: float = Field(1.0, gt=0.0, le=30.0)  # `command` re-sent until answered
    land_wait_s: float = Field(
        10.0, ge=0.0, le=60.0
    )  # on SIGINT, SIGTERM, SIGHUP: wait this long for landing

    @model_validator(mode="after")
    def _levels(self) -> Limits:
        if self.battery_critical > self.battery_warn:
            raise ValueError("battery_critical must not exceed battery_warn")
        return self

    def answer_times(self) -> AnswerTimes:
        return AnswerTimes(
            short_s=self.timeout_short_s,
            takeoff_land_s=self.timeout_takeoff_land_s,
            move_s=self.timeout_move_s,
            rotate_deg_s=self.rotate_deg_s,
            throw_window_s=self.throw_window_s,
            pad_reach_cm=self.pad_reach_cm,
        )
