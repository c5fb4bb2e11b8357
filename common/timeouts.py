"""How long an SDK command may take to be answered: one rule, for the driver and the client API.

The driver waits this long for each try (its `[driver]` section sets the times:
services/driver/limits.py, whose defaults are DEFAULT_TIMES). A client cannot know a
driver's section, so it waits for the driver's tries at the defaults and the slowest speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common import sdk


@dataclass(frozen=True)
class AnswerTimes:
    short_s: float = 1.0  # reads and simple commands
    takeoff_land_s: float = 10.0
    move_s: float = 5.0  # base of a move's timeout, plus distance / speed
    rotate_deg_s: float = 30.0
    throw_window_s: float = 5.0  # `throwfly` waits this long for the throw
    pad_reach_cm: float = 150.0  # how far from a pad a flight in its frame may start


DEFAULT_TIMES = AnswerTimes()
DEFAULT_TRIES = 3  # sends of a command harmless to repeat, or of the probe after one that is not


def answer_timeout(name: str, args: tuple[int | str, ...], speed_cm_s: float, times: AnswerTimes) -> float:
    """Reads and simple commands are short; a move's time grows with its distance at `speed_cm_s`
    (a straight move's; go, curve and jump carry their own speed)."""
    if name in ("takeoff", "land"):
        return times.takeoff_land_s
    if name == "throwfly":
        return times.takeoff_land_s + times.throw_window_s
    # In a pad's frame the start is anywhere the pad can be seen from: up to pad_reach_cm further.
    reach = times.pad_reach_cm if sdk.pad_of(name, args) is not None else 0.0
    if name in sdk.STRAIGHT_MOVES:
        return times.move_s + float(args[0]) / speed_cm_s
    if name in sdk.TURNS.values():
        return times.move_s + float(args[0]) / times.rotate_deg_s
    if name == "flip":
        return times.move_s
    if name == "go":
        x, y, z, speed = (float(a) for a in args[:4])
        return times.move_s + (math.hypot(x, y, z) + reach) / speed
    if name == "curve":
        p1 = [float(a) for a in args[0:3]]
        p2 = [float(a) for a in args[3:6]]
        length = math.hypot(*p1) + math.dist(p1, p2) + reach
        return times.move_s + 2.0 * length / float(args[6])
    if name == "jump":
        x, y, z, speed = (float(a) for a in args[:4])
        # fly to the point, then over mid2 (seen from there: within reach), then turn up to a full circle
        return times.move_s + (math.hypot(x, y, z) + 2.0 * reach) / speed + 360.0 / times.rotate_deg_s
    return times.short_s
