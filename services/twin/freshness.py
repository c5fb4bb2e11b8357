"""Freshness of a twin: stale when no state frame arrived for longer than a threshold; pure.

Times are the twin's own monotonic clock at arrival, not the frames'
receive times, which another machine's clock may have stamped.
"""

from __future__ import annotations

from enum import Enum


class Change(Enum):
    STALE = "stale"
    FRESH = "fresh"


class Freshness:
    def __init__(self, stale_after_s: float):
        self.stale_after_s = stale_after_s
        self.last_frame: float | None = None
        self.stale = True  # no state yet is no fresh state
        self.times_stale = 0

    def age(self, now: float) -> float | None:
        return None if self.last_frame is None else max(0.0, now - self.last_frame)

    def due(self) -> float | None:
        """When the state goes stale if no frame comes first; None while already stale (or before any)."""
        return None if self.stale or self.last_frame is None else self.last_frame + self.stale_after_s

    def on_frame(self, now: float) -> Change | None:
        """A frame arrived at `now`; FRESH if that ends a stale spell that followed fresh state."""
        was_stale, had_frames = self.stale, self.last_frame is not None
        self.last_frame = now
        self.stale = False
        return Change.FRESH if was_stale and had_frames else None

    def check(self, now: float) -> Change | None:
        """STALE once when the last frame grows older than the threshold."""
        if self.stale or self.last_frame is None:
            return None
        if now - self.last_frame > self.stale_after_s:
            self.stale = True
            self.times_stale += 1
            return Change.STALE
        return None
