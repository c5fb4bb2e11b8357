"""A route seen from another start: moved and turned so that it begins where a drone stands.

A route's commands are in the drone's body frame (`forward 50`, `cw 90`, `go x y z`), so they fly
the same shape from any start; only its recorded world poses, which the repeat checks and steers
to, depend on where it was recorded. Moving a route is one rigid transform of those poses: the
turn about z from the recorded start yaw to the drone's yaw, then the shift from the recorded start
position to the drone's. Heights are kept relative too, so a route recorded at 0.8 m and repeated
from 1.2 m flies 0.4 m higher all along.
"""

from __future__ import annotations

import math
from dataclasses import replace

from common.angles import wrap_deg
from services.rrn.route import Pose4, Route


def moved_to(route: Route, start: Pose4) -> Route:
    """`route` as flown from `start` (a drone's pose) instead of from its recorded start."""
    turn = wrap_deg(start.yaw - route.start.yaw)
    c, s = math.cos(math.radians(turn)), math.sin(math.radians(turn))
    origin = route.start

    def move(p: Pose4) -> Pose4:
        dx, dy = p.x - origin.x, p.y - origin.y
        return Pose4(
            start.x + c * dx - s * dy,
            start.y + s * dx + c * dy,
            start.z + p.z - origin.z,
            wrap_deg(p.yaw + turn),
        )

    return replace(
        route,
        start=start,
        steps=tuple(replace(step, pose=move(step.pose)) for step in route.steps),
        end=None if route.end is None else move(route.end),
    )
