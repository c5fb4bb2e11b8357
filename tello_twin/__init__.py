"""tello_twin: fly the twin's drones from Python scripts.

    from tello_twin import Drone

    with Drone(1) as d:          # holds a controller token: the deadman lands if the script dies
        d.takeoff()
        d.forward(50)
        print(d.battery(), d.pose())
        d.land()

`Drone` blocks, `AsyncDrone` is its asyncio twin, `Fleet` runs one action
on many drones; `tello_twin.djitellopy` offers djitellopy's Tello and
TelloSwarm over the same driver. docs/client.md has the whole API.
"""

from tello_twin.connection import Connection, RouterUnreachable
from tello_twin.drone import AsyncDrone, Drone
from tello_twin.errors import (
    CommandFailed,
    CommandRejected,
    CommandTimeout,
    FailsafeInProgress,
    LinkLost,
    NoDriver,
    TelloTwinError,
)
from tello_twin.fleet import Fleet, Result, Results

__all__ = [
    "AsyncDrone",
    "CommandFailed",
    "CommandRejected",
    "CommandTimeout",
    "Connection",
    "Drone",
    "FailsafeInProgress",
    "Fleet",
    "LinkLost",
    "NoDriver",
    "Result",
    "Results",
    "RouterUnreachable",
    "TelloTwinError",
]
