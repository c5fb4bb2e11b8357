"""State frames (tests/support/messages.py's, timed on T0) and a hand-cranked clock for the twin's pure tests."""

from __future__ import annotations

from dataclasses import dataclass

from tests.support.messages import T0
from tests.support.messages import state_frame as frame

__all__ = ["T0", "Clock", "frame"]


@dataclass
class Clock:
    now: float = T0

    def __call__(self) -> float:
        return self.now
