"""The `[mission]` config section."""

from __future__ import annotations

from pydantic import Field

from common.config import Section


class MissionConfig(Section):
    # Older twin poses count as stale. Loose: the twin flags a drone without state itself (`stale`); this
    # catches a twin that stopped, and a loaded machine delays poses by a second now and then.
    pose_max_age_s: float = Field(3.0, gt=0.0, le=30.0)
    outcome_timeout_s: float = Field(30.0, gt=0.0, le=300.0)  # s without a command's outcome: stop
    tick_s: float = Field(0.02, gt=0.0, le=1.0)  # how often a running mission checks its clock
    status_period_s: float = Field(1.0, gt=0.0, le=60.0)  # status is also re-published this often
