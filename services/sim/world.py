"""Every simulated drone of one process, stepped together: physics, power, sensors, state machines.

Pure (no sockets, no Zenoh): the caller passes the clock. The UDP edge
calls `handle` per datagram, `step` on its physics tick and `states`
on its state tick.
"""

from __future__ import annotations

import random
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.models import SimTruth
from services.sim.drone import Addr, Drone, DroneParams, Reply
from services.sim.physics import OFF, Physics, PhysicsParams
from services.sim.power import Power, PowerParams
from services.sim.scene import Pose
from services.sim.sensors import SensorParams, Sensors

MAX_STEP_S = 0.1  # a longer gap (a stalled process) is simulated as this much time


@dataclass(frozen=True)
class WorldParams:
    physics: PhysicsParams = PhysicsParams()
    power: PowerParams = PowerParams()
    sensors: SensorParams = SensorParams()
    drone: DroneParams = DroneParams()
    seed: int = 0
    wind: tuple[float, float] = (0.0, 0.0)


class World:
    def __init__(self, ids: list[str], params: WorldParams, now: float):
        n = len(ids)
        self.params = params
        rng = np.random.default_rng(params.seed)
        self.physics = Physics(n, params.physics, rng)
        self.physics.wind[:] = params.wind
        self.power = Power(n, params.power)
        self.sensors = Sensors(params.sensors, rng)
        self.drones = [
            Drone(
                drone_id,
                i,
                self.physics,
                self.power,
                params.drone,
                random.Random(f"{params.seed}/{drone_id}"),
                now,
            )
            for i, drone_id in enumerate(ids)
        ]
        self.last_step = now

    def handle(
        self, index: int, text: str, addr: Addr, now: float, arrived: float | None = None
    ) -> list[Reply]:
        return self.drones[index].handle(text, addr, now, arrived)

    def step(self, now: float) -> list[tuple[Drone, Reply]]:
        """Advance to `now`; returns the replies of moves that finished."""
        dt = min(now - self.last_step, MAX_STEP_S)
        self.last_step = now
        if dt <= 0.0:
            return []
        self.physics.step(dt)
        self.power.step(dt, self.physics.mode != OFF)
        out: list[tuple[Drone, Reply]] = []
        for drone in self.drones:
            for reply in drone.update(now):
                out.append((drone, reply))
        return out

    def states(self, indices: Sequence[int] | None = None) -> list[dict[str, float]]:
        """State datagram values of the drones at `indices` (default all), in that order."""
        return self.sensors.sample(self.physics, self.power, indices)

    def datagram(self, values: dict[str, float]) -> bytes:
        return self.sensors.datagram(values)

    def camera_pose(self, index: int) -> Pose:
        """The true pose of drone `index`, where its camera is."""
        x, y, z = self.physics.position()[index].tolist()
        return Pose(x, y, z, float(self.physics.yaw_wrapped()[index]))

    def truths(self, t: float | None = None, indices: Sequence[int] | None = None) -> list[SimTruth]:
        """Truth of the drones at `indices` (default all); each carries the commands received since
        that drone's previous truth, so a caller that drops a truth loses those (their `seq` shows it)."""
        t = time.time() if t is None else t
        pos = self.physics.position().tolist()
        vel = self.physics.true_velocity().tolist()
        yaw = self.physics.yaw_wrapped().tolist()
        bat = self.power.battery.tolist()
        return [
            SimTruth(
                id=d.id,
                t=t,
                x=pos[i][0],
                y=pos[i][1],
                z=pos[i][2],
                yaw=yaw[i],
                vx=vel[i][0],
                vy=vel[i][1],
                vz=vel[i][2],
                flying=d.flying,
                battery=bat[i],
                flight_state=d.flight_state(),
                received=d.take_heard(),
            )
            for i, d in (
                (i, self.drones[i]) for i in (range(len(self.drones)) if indices is None else indices)
            )
        ]
