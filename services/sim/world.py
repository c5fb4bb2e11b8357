"""Every simulated drone of one process, stepped together: physics, power, sensors, state machines.

Pure (no sockets, no Zenoh): the caller passes the clock. The UDP edge
calls `handle` per datagram, `step` on its physics tick and `states`
on its state tick.
"""

from __future__ import annotations

import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from common.angles import wrap_deg
from common.models import Collision, SimFaults, SimTruth
from common.pads import PadLayout
from services.sim.collide import hits
from services.sim.drone import Addr, DroneParams, SimDrone, SimReply
from services.sim.pads import PadDetector, PadParams, state_fields
from services.sim.physics import OFF, Physics, PhysicsParams
from services.sim.power import Power, PowerParams
from services.sim.scene import Pose
from services.sim.sensors import SensorParams, Sensors

if TYPE_CHECKING:  # shapely loads only in a process given a map
    from common.worldmap import WorldMap

MAX_STEP_S = 0.1  # a longer gap (a stalled process) is simulated as this much time


class WorldSection(PhysicsParams, PowerParams, SensorParams, DroneParams, PadParams):
    """Every constant of the simulated world: the cores' own sections in one, which `[sim]` extends
    (services.sim.config.SimConfig); each core reads its fields from it, nothing copies them."""

    seed: int = 0
    drift: tuple[float, float] = (0.0, 0.0)  # wind, world frame m/s (x, y)
    drone_radius_m: float = Field(default=0.1, gt=0.0, le=1.0)  # the body that collides with the map
    crash_speed_mps: float = Field(default=0.8, gt=0.0)  # a faster hit cuts the motors


@dataclass(frozen=True)
class WorldParams:
    """The world's constants and the pad layout on its floor (the shared `[pads]` section)."""

    sim: WorldSection = field(default_factory=WorldSection)
    pads: PadLayout = field(default_factory=PadLayout)


class World:
    def __init__(self, ids: list[str], params: WorldParams, now: float, worldmap: WorldMap | None = None):
        n = len(ids)
        self.params = params
        self.map = worldmap
        sim = params.sim
        rng = np.random.default_rng(sim.seed)
        self.physics = Physics(n, sim, rng)
        self.physics.wind[:] = sim.drift
        if worldmap is not None:
            for i, drone_id in enumerate(ids):
                start = worldmap.start(drone_id)
                if start is not None:
                    self.physics.offset[i] = start  # the drone's odometry starts at zero where it stands
        self.power = Power(n, sim)
        self.sensors = Sensors(sim, rng)
        self.drones = [
            SimDrone(
                drone_id,
                i,
                self.physics,
                self.power,
                sim,
                random.Random(f"{sim.seed}/{drone_id}"),
                now,
                PadDetector(
                    params.pads,
                    sim,
                    random.Random(f"{sim.seed}/{drone_id}/pads"),
                    noise=sim.noise,
                ),
                edu=sim.mission_pad,
            )
            for i, drone_id in enumerate(ids)
        ]
        self.last_step = now
        # Some drone has a task (whose end answers its requester) or may have one since the last
        # step: its steps must run on time. Without, a step's outcome shows only in what is read
        # from the world later, so the UDP loop may run it late, at its own time (services.sim.udp).
        self.busy = False
        self._detecting = False  # some drone detects pads (`mon`), as of the last full step

    def handle(
        self, index: int, text: str, addr: Addr, now: float, arrived: float | None = None
    ) -> list[SimReply]:
        self.busy = True  # the command may have started a task; the next step tells
        return self.drones[index].handle(text, addr, now, arrived)

    def read(self, index: int, name: str, addr: Addr) -> list[SimReply]:
        """The answer to a read of a drone without a task (SimDrone.read), which cannot start one;
        `hear` records the datagram once the answer is sent."""
        return self.drones[index].read(name, addr)

    def hear(self, index: int, text: str, now: float, arrived: float | None = None) -> None:
        self.drones[index].hear(text, now, arrived)

    def apply_faults(self, index: int, faults: SimFaults) -> None:
        self.busy = True  # an emptied battery lands the drone at the next step
        self.drones[index].apply_faults(faults)

    def step(self, now: float) -> list[tuple[SimDrone, SimReply]]:
        """Advance to `now`; returns the replies of moves that finished."""
        dt = min(now - self.last_step, MAX_STEP_S)
        self.last_step = now
        if dt <= 0.0:
            return []
        if self.map is None:
            self.physics.step(dt)
        else:
            before = (self.physics.odo.copy(), self.physics.offset.copy())
            self.physics.step(dt)
            self._collide(before, dt, now)
        powered = self.physics.mode != OFF
        self.power.step(dt, powered)
        # A drone with its motors off, no task and no pad detection has nothing to update. A fleet
        # all so (no task: none since the last step either, as a command makes the world busy)
        # costs one array test per step, not a test per drone.
        if not (self.busy or self._detecting or powered.any()):
            return []
        out: list[tuple[SimDrone, SimReply]] = []
        for drone, on in zip(self.drones, powered.tolist()):
            if not on and drone.task is None and not drone.pad_detection:
                continue
            for reply in drone.update(now):
                out.append((drone, reply))
        self.busy = any(drone.task is not None for drone in self.drones)
        self._detecting = any(drone.pad_detection for drone in self.drones)
        return out

    def step_many(self, times: Sequence[float]) -> list[tuple[SimDrone, SimReply]]:
        """`step` at each of `times` in turn (ascending); returns the replies of moves that finished.

        A fleet at rest (hovering still or parked), with no task, no map to hit, no pad detection
        and no safety rule due before the last time, runs them in one pass: nothing in it changes
        but drift, battery and temperature, which take the steps in closed form, and no drone's
        update would act.
        """
        last = times[-1] if times else self.last_step
        if len(times) < 2 or self.busy or self.map is not None or not self.physics.at_rest():
            return [out for now in times for out in self.step(now)]
        p = self.params.sim
        powered = self.physics.mode != OFF
        if any(
            d.pad_detection or (on and last - d.last_cmd > p.watchdog_s)
            for d, on in zip(self.drones, powered.tolist())
        ) or not self.power.lasts(last - self.last_step, p.land_battery_pct):
            return [out for now in times for out in self.step(now)]
        gaps = (min(b - a, MAX_STEP_S) for a, b in zip([self.last_step, *times], times))
        dts = [dt for dt in gaps if dt > 0.0]
        self.last_step = last
        if dts:
            self.physics.step_at_rest(dts)
            self.power.step_many(dts, powered)
        return []

    def _collide(self, before: tuple[np.ndarray, np.ndarray], dt: float, now: float) -> None:
        assert self.map is not None
        ph = self.physics
        odo, offset = before
        if ph.any_held:
            ph.held[:] = False
            ph.any_held = False
        moved = ph.position() - np.column_stack([odo[:, :2] + offset, odo[:, 2]])
        speeds = np.linalg.norm(moved, axis=1) / dt
        airborne = (ph.mode != OFF) & (ph.odo[:, 2] > 0.0)
        for hit in hits(
            self.map,
            ph.position(),
            speeds,
            airborne,
            self.params.sim.drone_radius_m,
            self.params.sim.crash_speed_mps,
        ):
            i = hit.index
            ph.odo[i], ph.offset[i] = odo[i], offset[i]
            ph.vel[i] = 0.0
            ph.held[i] = True
            ph.any_held = True
            ph.changed()
            self.drones[i].collided(hit.what, hit.speed, hit.crashed, now)

    def states(self, indices: Sequence[int] | None = None) -> list[dict[str, float]]:
        """State datagram values of the drones at `indices` (default all), in that order."""
        values = self.sensors.sample(self.physics, self.power, indices)
        if self.params.sim.mission_pad:
            for i, v in zip(range(len(self.drones)) if indices is None else indices, values):
                d = self.drones[i]
                v.update(state_fields(d.pad_fix, d.pad_detection, v["pitch"], v["roll"]))
        return values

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
        ph = self.physics
        rows = np.arange(ph.n) if indices is None else np.asarray(indices, dtype=np.intp)
        # One tolist() per array and plain floats after it, as Sensors.sample: numpy's cost per
        # call, not the arithmetic, is what a slot's few truths cost.
        odo = ph.odo[rows].tolist()
        offset = ph.offset[rows].tolist()
        vel = ph.vel[rows].tolist()
        dist = (ph.wind[rows] + ph.drift_vel[rows]).tolist()
        modes = ph.mode[rows].tolist()
        yaws = ph.yaw[rows].tolist()
        rates = ph.yaw_rate_now[rows].tolist()
        bats = self.power.battery[rows].tolist()
        out: list[SimTruth] = []
        for k, i in enumerate(rows.tolist()):
            d = self.drones[i]
            x, y, z = odo[k]
            vx, vy, vz = vel[k]
            on = modes[k] != OFF
            # What the drone does not know about moves it too, in the air (Physics.true_velocity).
            air = 1.0 if on and z > 0.0 else 0.0
            collision = d.collision
            # Validated: pydantic-core's construction costs half of model_construct's Python.
            out.append(
                SimTruth(
                    id=d.id,
                    t=t,
                    x=x + offset[k][0],
                    y=y + offset[k][1],
                    z=z,
                    yaw=wrap_deg(yaws[k]),
                    vx=vx + dist[k][0] * air,
                    vy=vy + dist[k][1] * air,
                    vz=vz,
                    flying=on and (z > 0.0 or d.task is not None),  # SimDrone.flying
                    battery=bats[k],
                    flight_state=d.flight_state_of(on, z, yaws[k], (vx, vy, vz), rates[k]),
                    collision=None
                    if collision is None
                    else Collision(
                        t=t - (self.last_step - collision.at),
                        what=collision.what,
                        speed=round(collision.speed, 3),
                        crashed=collision.crashed,
                    ),
                    received=d.take_heard(),
                )
            )
        return out
