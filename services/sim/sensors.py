"""State datagram values from the truth, with the real drone's conventions, quantization and noise.

Conventions (docs/design.md, "World frame and conventions"): vgx/vgy/vgz
are integers in dm/s (configurable cm/s) in the body frame, NED-like: vgx
forward, vgy right, vgz down (configurable "world": x along the power-on
heading, y to its right, z down). yaw: integer deg, clockwise positive,
-180..180 from the power-on heading. tof and h in cm (tof ~10 on the ground, 6553 out of
range), baro in metres, agx..agz in 0.001 g with agz ~ -1000 when still.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from common import sdk
from common.angles import wrap_deg
from common.config import Section
from services.sim.physics import GRAVITY, OFF, Physics
from services.sim.power import Power

VelocityUnit = Literal["dm/s", "cm/s"]
VelocityFrame = Literal["body", "world"]

TOF_GROUND_CM = 10.0
TOF_MAX_CM = 800.0  # beyond this the time-of-flight sensor reports out of range
TOF_OUT_OF_RANGE = 6553.0


class SensorParams(Section):
    """The state datagram's conventions and noise; a part of the `[sim]` section (services.sim.config)."""

    velocity_unit: VelocityUnit = "dm/s"
    velocity_frame: VelocityFrame = "body"
    mission_pad: bool = False
    noise: bool = True
    baro_base_m: float = 100.0  # barometric altitude of the take-off spot
    baro_noise_m: float = 0.04
    tof_noise_cm: float = 1.0
    vel_noise_mps: float = 0.02
    acc_noise_g: float = 0.004
    att_noise_deg: float = 0.3


class Sensors:
    def __init__(self, params: SensorParams, rng: np.random.Generator):
        self.p = params
        self.rng = rng

    def sample(
        self, physics: Physics, power: Power, indices: Sequence[int] | None = None
    ) -> list[dict[str, float]]:
        """The state values now of the drones at `indices` (default all), in SDK units, before formatting.

        Only those drones' rows are computed: the UDP edge asks for one slot of the fleet at a time.
        Their rows come out of numpy in one tolist() per array and the arithmetic runs on plain
        floats: a slot holds a few drones, where numpy's cost per call, not the arithmetic, is
        what a sample costs (and a wake that has been asleep pays it several times over).
        """
        p = self.p
        rows = np.arange(physics.n) if indices is None else np.asarray(indices, dtype=np.intp)
        n = len(rows)
        vel_n, scalar_n = self._noise(n)
        odo = physics.odo[rows].tolist()
        own_vel = physics.vel[rows].tolist()
        disturbance = physics.wind[rows] + physics.drift_vel[rows]
        if physics.any_held:  # a plain bool: the usual sample pays no array op for it
            disturbance *= ~physics.held[rows, None]
        dist = disturbance.tolist()
        acc = physics.acc[rows].tolist()
        modes = physics.mode[rows].tolist()
        yaws = physics.yaw[rows].tolist()
        temps = power.temperature[rows].tolist()
        motor = power.motor_time[rows].tolist()
        bats = power.battery[rows].tolist()
        body = p.velocity_frame == "body"
        scale = 10.0 if p.velocity_unit == "dm/s" else 100.0
        out: list[dict[str, float]] = []
        for k in range(n):
            z_odo = odo[k][2]
            on = modes[k] != OFF
            airborne, flying = on and z_odo > 0.0, on or z_odo > 0.0
            vx, vy, vz = own_vel[k]
            if airborne:  # the true velocity: what the drone does not know about moves it too (unless held)
                vx, vy = vx + dist[k][0], vy + dist[k][1]
            vx, vy, vz = vx + vel_n[3 * k], vy + vel_n[3 * k + 1], vz + vel_n[3 * k + 2]
            yaw = yaws[k]
            c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
            if body:
                vx, vy = c * vx + s * vy, -s * vx + c * vy
            ax, ay, az = acc[k]
            ax, ay = c * ax + s * ay, -s * ax + c * ay  # body frame
            pitch_n, roll_n, agx_n, agy_n, agz_n, tof_n, baro_n = scalar_n[k]
            # A multicopter tilts to accelerate: nose down (pitch < 0) to speed up forwards,
            # right side down (roll > 0) to speed up to the right.
            pitch = -math.degrees(math.atan2(ax, GRAVITY)) + pitch_n if flying else 0.0
            roll = math.degrees(math.atan2(-ay, GRAVITY)) + roll_n if flying else 0.0
            z = max(z_odo, 0.0)
            tof = z * 100.0 + TOF_GROUND_CM + tof_n
            templ = math.floor(temps[k])
            # Whole numbers (round() halves to even, as numpy's round does), baro to cm; SDK axes are
            # forward, right, down: y and z of the REP-103 vectors flipped. In sdk.STATE_FIELDS' order.
            out.append(
                {
                    "pitch": float(round(pitch)),
                    "roll": float(round(roll)),
                    "yaw": float(round(wrap_deg(-yaw))),  # the SDK's yaw: clockwise positive
                    "vgx": float(round(vx * scale)),
                    "vgy": float(round(-vy * scale)),
                    "vgz": float(round(-vz * scale)),
                    "templ": float(templ),
                    "temph": float(templ + 2),
                    "tof": TOF_OUT_OF_RANGE if tof > TOF_MAX_CM else float(round(max(tof, 0.0))),
                    "h": float(round(z * 100.0)),
                    "bat": float(round(bats[k])),
                    "time": float(math.floor(motor[k])),
                    "baro": round((p.baro_base_m + z + baro_n) * 100.0) / 100.0,
                    "agx": _rint(ax / GRAVITY * 1000.0 + agx_n),
                    "agy": _rint(-ay / GRAVITY * 1000.0 + agy_n),
                    "agz": _rint(-(1000.0 + az / GRAVITY * 1000.0) + agz_n),
                }
            )
        return out

    def _noise(self, n: int) -> tuple[list[float], list[tuple[float, ...]]]:
        """Gaussian noise of `n` drones: velocity (3 a drone, flat) and each drone's seven scalar
        channels (pitch, roll, agx, agy, agz, tof, baro), zeros where a sigma is 0.

        One draw for all: the generator fills it in order, so each block holds what a draw of its
        own would (numpy's per-call overhead, not the sampling, is what a draw costs for a few drones).
        """
        p = self.p
        g = p.acc_noise_g * 1000.0
        sigmas = (p.att_noise_deg, p.att_noise_deg, g, g, g, p.tof_noise_cm, p.baro_noise_m)
        live = p.noise
        widths = [3 * n if live and p.vel_noise_mps > 0 else 0] + [
            n if live and sg > 0 else 0 for sg in sigmas
        ]
        total = sum(widths)
        flat = self.rng.standard_normal(total).tolist() if total else []
        at = widths[0]
        vel = [v * p.vel_noise_mps for v in flat[:at]] if at else [0.0] * (3 * n)
        scalars: list[list[float]] = []
        for sigma, width in zip(sigmas, widths[1:]):
            scalars.append([v * sigma for v in flat[at : at + width]] if width else [0.0] * n)
            at += width
        return vel, list(zip(*scalars))

    def datagram(self, values: dict[str, float]) -> bytes:
        return sdk.format_state_text(values, mission_pad=self.p.mission_pad)


def _rint(x: float) -> float:
    """`x` rounded to a whole number as numpy's round does, keeping the sign of a zero: the datagram
    writes these fields with decimals, where a small negative value reads -0.00, as the drone's do."""
    return math.copysign(float(round(x)), x)
