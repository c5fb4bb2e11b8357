"""Recording a route: the commands the driver accepted, each with its time and the twin's pose then.

What is recorded: every command on tello/<id>/cmd that the driver accepted
(its `accepted` event), in the order accepted, except
- rrn's own commands (source `rrn`): a repeat is never recorded into a route;
- commands that do not fly the route: reads (`battery?` ...), `command`,
  `streamon`/`streamoff`, `wifi`, and `emergency` (a route that needs an
  emergency stop is not one to fly again).
Rejected commands never reach the drone, so they are not part of the route.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

from common.models import Command
from services.rrn.route import Pose4, StartState

log = logging.getLogger(__name__)

NOT_RECORDED = frozenset({"command", "streamon", "streamoff", "wifi", "emergency"})
RRN_SOURCE = "rrn"


class RouteSink(Protocol):
    def append(self, t: float, command: Command, pose: Pose4) -> None: ...
    def finish(self, t: float, end: Pose4) -> None: ...


def recordable(command: Command) -> bool:
    return command.cmd not in NOT_RECORDED and not command.cmd.endswith("?")


@dataclass
class RouteRecorder:
    """One recording in progress. Times are seconds since `started` (the clock is the caller's)."""

    drone_id: str
    name: str
    sink: RouteSink
    started: float
    start_state: StartState
    commands: int = 0

    def on_accepted(self, t: float, command: Command, pose: Pose4) -> bool:
        """Record one accepted command with the twin's pose at time `t`; False if it is not recorded."""
        if command.source == RRN_SOURCE or not recordable(command):
            return False
        if self.commands == 0 and self.start_state == "ground" and command.cmd != "takeoff":
            log.info(
                "drone %s: route %s: ignoring %r before takeoff", self.drone_id, self.name, command.sdk_text()
            )
            return False
        self.sink.append(max(0.0, t - self.started), command, pose)
        self.commands += 1
        log.info(
            "drone %s: route %s: step %d %s", self.drone_id, self.name, self.commands - 1, command.sdk_text()
        )
        return True

    def stop(self, t: float, end: Pose4) -> None:
        self.sink.finish(max(0.0, t - self.started), end)
