"""The `[rrn]` config section: the repeat's settings (services.rrn.repeat.Settings) and the service's own."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from services.rrn.repeat import Settings


class RrnConfig(Settings):
    routes_dir: Path = Path("routes")  # route files go to <routes_dir>/<id>/<name>.csv
    mode: Literal["open", "closed"] = "closed"  # default repeat mode
    tick_s: float = Field(0.05, gt=0.0, le=1.0)  # how often a repeat checks its clock
    status_period_s: float = Field(1.0, gt=0.0, le=60.0)  # status is also re-published this often
