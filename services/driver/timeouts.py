"""How long the driver waits for each kind of command's answer before it counts as late."""

from __future__ import annotations

import math

from common import sdk
from common.models import Command
from services.driver.limits import Limits


def timeout(limits: Limits, command: Command, speed_cm_s: float) -> float:
    """Reads and simple commands are short; a move's time grows with its distance at the current speed."""
    name, args = command.cmd, command.args
    if name in ("takeoff", "land"):
        return limits.timeout_takeoff_land_s
    if name == "throwfly":
        return limits.timeout_takeoff_land_s + limits.throw_window_s
    # In a pad's frame the start is anywhere the pad can be seen from: up to pad_reach_cm further.
    reach = limits.pad_reach_cm if sdk.pad_of(name, args) is not None else 0.0
    if name in sdk.STRAIGHT_MOVES:
        return limits.timeout_move_s + float(args[0]) / speed_cm_s
    if name in sdk.TURNS.values():
        return limits.timeout_move_s + float(args[0]) / limits.rotate_deg_s
    if name == "flip":
        return limits.timeout_move_s
    if name == "go":
        x, y, z, speed = (float(a) for a in args[:4])
        return limits.timeout_move_s + (math.hypot(x, y, z) + reach) / speed
    if name == "curve":
        p1 = [float(a) for a in args[0:3]]
        p2 = [float(a) for a in args[3:6]]
        length = math.hypot(*p1) + math.dist(p1, p2) + reach
        return limits.timeout_move_s + 2.0 * length / float(args[6])
    if name == "jump":
        x, y, z, speed = (float(a) for a in args[:4])
        # fly to the point, then over mid2 (seen from there: within reach), then turn up to a full circle
        return (
            limits.timeout_move_s + (math.hypot(x, y, z) + 2.0 * reach) / speed + 360.0 / limits.rotate_deg_s
        )
    return limits.timeout_short_s
