"""Motion model of every simulated drone of one process, vectorised over drones (numpy).

Each drone flies in one of three modes:

- OFF: motors stopped; on the ground it stays put, in the air it falls.
- POSITION: fly to a target point (odometry frame) at most at the given speed.
- VELOCITY: hold a commanded body-frame velocity (rc sticks; zero = hover).

and its yaw either turns to a target (TURN) or follows a commanded rate.
Velocity changes are acceleration-limited. The drone's own odometry
(`odo`) integrates only its own velocity, as a real Tello's optical flow
does when it "thinks" it flew 50 cm; the true position adds what the drone
does not know about: wind, a seeded slow drift and seeded jitter. So a move
ends exactly where the drone meant to go in its odometry, and wind shows up
as error in the world, as on a real drone.

Frames: world REP-103 (x forward at power-on, y left, z up, yaw counter-
clockwise positive, degrees, kept unwrapped inside and wrapped on output).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import Field

from common.angles import wrap_deg
from common.config import Section

GRAVITY = 9.81

OFF = 0
POSITION = 1
VELOCITY = 2


class PhysicsParams(Section):
    """The motion model's constants; a part of the `[sim]` section (services.sim.config)."""

    accel: float = Field(default=2.0, gt=0.0)  # m/s^2, horizontal and vertical acceleration limit
    yaw_rate: float = Field(default=90.0, gt=0.0)  # deg/s, rotation rate of cw/ccw
    yaw_accel: float = 360.0  # deg/s^2
    min_height: float = 0.2  # m, lowest height a flying drone descends to (except when landing)
    fall_drag: float = 0.5  # 1/s, horizontal slow-down of a falling drone
    jitter_mps: float = Field(default=0.01, ge=0.0, le=1.0)  # 1-sigma of the hover wobble while flying
    slow_drift_mps: float = Field(default=0.003, ge=0.0, le=1.0)  # 1-sigma of the wandering drift
    slow_drift_tau: float = 20.0  # s, correlation time of the slow drift
    arrive_tol: float = 0.002  # m
    arrive_yaw_tol: float = 0.2  # deg
    noise: bool = True  # False: no wobble and no drift (with no sensor noise: deterministic)


class Physics:
    """Truth and control state of `n` drones; `step(dt)` advances all of them at once."""

    def __init__(self, n: int, params: PhysicsParams, rng: np.random.Generator):
        self.n = n
        self.p = params
        self.rng = rng
        self.mode = np.full(n, OFF, dtype=np.int8)
        self.odo = np.zeros((n, 3))  # where the drone believes it is (its own motion only)
        self.offset = np.zeros((n, 2))  # what the drone does not know: wind, drift, jitter (x, y)
        self.vel = np.zeros((n, 3))  # own velocity, world frame, m/s
        self.acc = np.zeros((n, 3))  # own acceleration of the last step, world frame, m/s^2
        self.yaw = np.zeros(n)  # deg, unwrapped, CCW positive
        self.yaw_rate_now = np.zeros(n)  # deg/s
        self.target = np.zeros((n, 3))
        self.speed = np.ones(n)  # m/s, cap of POSITION moves
        self.floor = np.full(n, params.min_height)  # lowest z of POSITION/VELOCITY flight
        self.cmd_body = np.zeros((n, 3))  # VELOCITY mode: forward, left, up, m/s
        self.turning = np.zeros(n, dtype=bool)
        self.yaw_target = np.zeros(n)
        self.yaw_cmd = np.zeros(n)  # deg/s when not turning
        self.wind = np.zeros((n, 2))  # m/s, world x, y (fault injection)
        self.drift_vel = np.zeros((n, 2))  # m/s, current slow drift
        self.arrived = np.zeros(n, dtype=bool)  # POSITION target reached in the last step
        self.turned = np.zeros(n, dtype=bool)  # yaw target reached in the last step
        # Held by a wall or an obstacle in the last step (set by the world's collision check): the
        # wind presses it there, and its ground speed, what its optical flow sees, is zero.
        self.held = np.zeros(n, dtype=bool)
        self.any_held = False
        # What a resting fleet's steps would otherwise ask numpy again at every step, kept until
        # a command or a step not at rest changes the arrays: at_rest(), None
        # until asked; which drones are in the air then; acc, arrived and turned zeroed since.
        self._still: bool | None = None
        self._air = np.zeros(n, dtype=bool)
        self._air_all = self._air_any = False
        self._quiet = False

    def changed(self) -> None:
        """The arrays changed (a command, a step, a collision's stop written from outside):
        what at_rest() and the steps at rest keep must be looked at again."""
        self._still = None
        self._quiet = False

    # ---- commands (one drone) ------------------------------------------

    def go_to(self, i: int, target: np.ndarray, speed: float, floor: float | None = None) -> None:
        self.changed()
        self.mode[i] = POSITION
        self.floor[i] = self.p.min_height if floor is None else floor
        self.target[i] = target
        self.target[i, 2] = max(self.target[i, 2], self.floor[i])
        self.speed[i] = speed
        self.arrived[i] = False

    def go_body(self, i: int, delta_body: tuple[float, float, float], speed: float) -> None:
        """Fly `delta_body` (forward, left, up, m) from where the drone believes it is."""
        self.go_to(i, self.odo[i] + self.body_to_world(i, np.asarray(delta_body, dtype=float)), speed)

    def turn(self, i: int, degrees_ccw: float) -> None:
        self.changed()
        self.turning[i] = True
        self.yaw_target[i] = self.yaw[i] + degrees_ccw
        self.turned[i] = False

    def fly_velocity(self, i: int, forward: float, left: float, up: float, yaw_rate_ccw: float) -> None:
        self.changed()
        self.mode[i] = VELOCITY
        self.floor[i] = self.p.min_height
        self.cmd_body[i] = (forward, left, up)
        self.turning[i] = False
        self.yaw_cmd[i] = yaw_rate_ccw

    def hover(self, i: int) -> None:
        self.fly_velocity(i, 0.0, 0.0, 0.0, 0.0)

    def motors_off(self, i: int) -> None:
        self.changed()
        self.mode[i] = OFF
        self.turning[i] = False
        self.yaw_cmd[i] = 0.0

    # ---- queries -------------------------------------------------------

    def flying(self) -> np.ndarray:
        return (self.mode != OFF) | (self.odo[:, 2] > 0.0)

    def position(self) -> np.ndarray:
        """True position, world frame (n, 3)."""
        out = self.odo.copy()
        out[:, :2] += self.offset
        return out

    def true_velocity(self) -> np.ndarray:
        out = self.vel.copy()
        out[:, :2] += self._disturbance() * self._airborne()[:, None]
        return out

    def yaw_wrapped(self) -> np.ndarray:
        return wrap_deg(self.yaw)

    def body_to_world(self, i: int, v: np.ndarray) -> np.ndarray:
        c, s = np.cos(np.radians(self.yaw[i])), np.sin(np.radians(self.yaw[i]))
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])

    # ---- the step --------------------------------------------------------

    def step(self, dt: float) -> None:
        # A block whose mode no drone is in is skipped (its masked writes would change nothing):
        # with a few drones, numpy's per-call overhead, not the arithmetic, is what a step costs.
        if dt <= 0.0:
            return
        if self.at_rest():
            # Nothing moves but what the drones do not know about: the rest of the step is a no-op.
            self._quieten()
            self._step_disturbance(dt, at_rest=True)
            return
        p = self.p
        old_vel = self.vel.copy()
        desired = np.zeros((self.n, 3))

        pos_mode = self.mode == POSITION
        any_pos = bool(pos_mode.any())
        if any_pos:
            err = self.target - self.odo
            dist = np.linalg.norm(err, axis=1)
            reach = np.minimum(self.speed, np.sqrt(2.0 * p.accel * dist))
            with np.errstate(invalid="ignore", divide="ignore"):
                dir_ = np.where(dist[:, None] > 1e-9, err / dist[:, None], 0.0)
            desired[pos_mode] = (dir_ * reach[:, None])[pos_mode]

        vel_mode = self.mode == VELOCITY
        if vel_mode.any() and self.cmd_body[vel_mode].any():
            c, s = np.cos(np.radians(self.yaw)), np.sin(np.radians(self.yaw))
            b = self.cmd_body
            world = np.stack([c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1], b[:, 2]], axis=1)
            desired[vel_mode] = world[vel_mode]

        powered = self.mode != OFF
        dv = desired - self.vel
        if dv.any():
            dvn = np.linalg.norm(dv, axis=1)
            limit = p.accel * dt
            scale = np.where(dvn > limit, limit / np.maximum(dvn, 1e-12), 1.0)
            new_vel = self.vel + dv * scale[:, None]
        else:
            new_vel = old_vel.copy()

        off = ~powered
        if off.any():
            falling = off & (self.odo[:, 2] > 0.0)
            new_vel[off, :2] = self.vel[off, :2] * max(0.0, 1.0 - p.fall_drag * dt)
            new_vel[off, 2] = np.where(falling[off], self.vel[off, 2] - GRAVITY * dt, 0.0)
            new_vel[off & ~falling] = 0.0

        # Snapping onto a target or the ground below is a modelling step, not a felt jolt.
        self.acc = (new_vel - old_vel) / dt
        step = new_vel * dt
        self.arrived[:] = False
        self.odo += step
        if any_pos:
            overshoot = pos_mode & (np.linalg.norm(step, axis=1) >= dist)
            done = pos_mode & ((dist <= p.arrive_tol) | overshoot)
            self.odo[done] = self.target[done]
            new_vel[done] = 0.0
            self.arrived[done] = True

        # Powered flight never sinks below the floor; an unpowered drone stops on the ground.
        low = powered & (self.odo[:, 2] < self.floor)
        if low.any():
            self.odo[low, 2] = self.floor[low]
            new_vel[low, 2] = np.maximum(new_vel[low, 2], 0.0)
        ground = self.odo[:, 2] < 0.0
        if ground.any():
            self.odo[ground, 2] = 0.0
            new_vel[ground] = 0.0

        self.vel = new_vel
        self._step_yaw(dt, powered)
        self._step_disturbance(dt)
        self.changed()

    def step_at_rest(self, dts: Sequence[float]) -> None:
        """`step(dt)` for each of `dts` in turn, in one pass, of a fleet that `at_rest()`.

        Only what the drones do not know about moves: the slow drift and the
        offset it, the wind and the jitter carry. The normals are drawn in one
        call, so they are those of one draw per step. In plain floats: this runs
        for small fleets only (a large one's loop wakes for each step), where
        numpy's per-call cost is the whole cost of a step.
        """
        if not self.at_rest():  # also what keeps who is in the air
            raise ValueError("step_at_rest: the fleet is not at rest")
        p = self.p
        self._quieten()
        slow_drift = p.slow_drift_mps if p.noise else 0.0
        jitter = p.jitter_mps if p.noise else 0.0
        draws = (slow_drift > 0.0) + (jitter > 0.0)
        per_step = draws * self.n * 2
        normals = self.rng.standard_normal(len(dts) * per_step).tolist() if draws else []
        drift = self.drift_vel.ravel().tolist()
        wind = self.wind.ravel().tolist()
        move = [0.0] * (self.n * 2)
        for k, dt in enumerate(dts):
            at = k * per_step
            if slow_drift > 0.0:
                a = dt / p.slow_drift_tau
                gain = slow_drift * math.sqrt(2.0 * a)
                drift = [d + (normals[at + j] * gain - a * d) for j, d in enumerate(drift)]
                at += self.n * 2
            wobble = normals[at : at + self.n * 2] if jitter > 0.0 else [0.0] * (self.n * 2)
            move = [m + (w + d) * dt + jitter * dt * n for m, w, d, n in zip(move, wind, drift, wobble)]
        self.drift_vel[:] = np.reshape(drift, (self.n, 2))
        if self._air_all:
            self.offset += np.reshape(move, (self.n, 2))
        elif self._air_any:
            self.offset += np.reshape(move, (self.n, 2)) * self._air[:, None]

    def _quieten(self) -> None:
        """A step at rest's acceleration and events: none (written once, until the next change)."""
        if not self._quiet:
            self.acc.fill(0.0)
            self.arrived[:] = False
            self.turned[:] = False
            self._quiet = True

    def _step_yaw(self, dt: float, powered: np.ndarray) -> None:
        self.turned[:] = False
        if not (self.turning.any() or self.yaw_cmd.any() or self.yaw_rate_now.any()):
            return  # no drone turns or is asked to: the step would leave every yaw as it is
        p = self.p
        err = self.yaw_target - self.yaw
        reach = np.minimum(p.yaw_rate, np.sqrt(2.0 * p.yaw_accel * np.abs(err)))
        desired = np.where(self.turning, np.sign(err) * reach, self.yaw_cmd)
        desired = np.where(powered, desired, 0.0)
        rate = self.yaw_rate_now + np.clip(desired - self.yaw_rate_now, -p.yaw_accel * dt, p.yaw_accel * dt)
        step = rate * dt
        done = self.turning & ((np.abs(err) <= p.arrive_yaw_tol) | (np.abs(step) >= np.abs(err)))
        self.yaw += step
        self.yaw[done] = self.yaw_target[done]
        rate[done] = 0.0
        self.turned[done] = True
        self.turning[done] = False
        self.yaw_cmd[done] = 0.0
        self.yaw_rate_now = rate

    def at_rest(self) -> bool:
        """Every drone is at rest, its yaw still: hovering (a zero stick command, above its floor)
        or parked (motors off on the ground). A step then moves only what the drones do not know
        about, which the full step would compute the same (a parked drone stays where it is).

        Kept from one ask to the next until a command or a step not at rest changes the arrays it
        reads (a step at rest leaves them as they are): a resting fleet asks at every step.
        """
        if self._still is None:
            hovering = self.mode == VELOCITY
            z = self.odo[:, 2]
            self._still = bool(
                not (self.vel.any() or self.turning.any() or self.yaw_cmd.any() or self.yaw_rate_now.any())
                and ((hovering & (z >= self.floor)) | ((self.mode == OFF) & (z == 0.0))).all()
                and not self.cmd_body[hovering].any()
            )
            if self._still:  # a step at rest moves no drone's height: who is in the air stays so
                self._air = self._airborne()
                self._air_all, self._air_any = bool(self._air.all()), bool(self._air.any())
        return self._still

    def _airborne(self) -> np.ndarray:
        return (self.mode != OFF) & (self.odo[:, 2] > 0.0)

    def _disturbance(self) -> np.ndarray:
        return self.wind + self.drift_vel

    def _step_disturbance(self, dt: float, at_rest: bool = False) -> None:
        p = self.p
        slow_drift = p.slow_drift_mps if p.noise else 0.0
        jitter = p.jitter_mps if p.noise else 0.0
        # One draw for both kicks: the generator fills them in order, so the values are those of two draws.
        draws = (slow_drift > 0.0) + (jitter > 0.0)
        normals = self.rng.standard_normal((draws, self.n, 2)) if draws else None
        if slow_drift > 0.0:
            assert normals is not None
            # Ornstein-Uhlenbeck: wanders slowly around zero with std slow_drift.
            a = dt / p.slow_drift_tau
            kick = normals[0]
            kick *= slow_drift
            kick *= math.sqrt(2.0 * a)
            kick -= a * self.drift_vel
            self.drift_vel += kick
        if at_rest:  # who is in the air is what at_rest() found
            air, some, every = self._air, self._air_any, self._air_all
        else:
            air = self._airborne()
            some = bool(air.any())
            every = some and bool(air.all())
        if not some:
            return  # the offset moves only in the air; the drift above wanders on regardless
        move = self._disturbance()
        move *= dt
        if jitter > 0.0:
            assert normals is not None
            wobble = normals[-1]
            wobble *= jitter
            wobble *= dt
            move += wobble
        if every:
            self.offset += move
        else:
            self.offset += move * air[:, None]
