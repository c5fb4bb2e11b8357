"""State datagram values from the truth, with the real drone's conventions, quantization and noise.

Conventions (docs/design.md, "World frame and conventions"): vgx/vgy/vgz
are integers in dm/s (configurable cm/s) in the body frame, NED-like: vgx
forward, vgy right, vgz down (configurable "world": x along the power-on
heading, y to its right, z down). yaw: integer deg, clockwise positive,
-180..180 from the power-on heading. tof and h in cm (tof ~10 on the ground, 6553 out of
range), baro in metres, agx..agz in 0.001 g with agz ~ -1000 when still.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from common import sdk
from common.angles import wrap_deg
from common.config import Section
from services.sim.physics import GRAVITY, Physics, to_body
from services.sim.power import Power

VelocityUnit = Literal["dm/s", "cm/s"]
VelocityFrame = Literal["body", "world"]

TOF_GROUND_CM = 10.0
TOF_MAX_CM = 800.0  # beyond this the time-of-flight sensor reports out of range
TOF_OUT_OF_RANGE = 6553.0
BARO_COLUMN = sdk.STATE_FIELDS.index("baro")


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
        """
        p = self.p
        rows = np.arange(physics.n) if indices is None else np.asarray(indices, dtype=np.intp)
        n = len(rows)
        g = p.acc_noise_g * 1000.0
        vel_n, pitch_n, roll_n, agx_n, agy_n, agz_n, tof_n, baro_n = self._noise(
            n,
            (
                (p.vel_noise_mps, 3),
                (p.att_noise_deg, 1),
                (p.att_noise_deg, 1),
                (g, 1),
                (g, 1),
                (g, 1),
                (p.tof_noise_cm, 1),
                (p.baro_noise_m, 1),
            ),
        )

        pos = physics.position()[rows]
        vel = physics.true_velocity()[rows] + vel_n
        yaw = physics.yaw[rows]
        if p.velocity_frame == "body":
            v = to_body(vel, yaw)
        else:
            v = vel
        scale = 10.0 if p.velocity_unit == "dm/s" else 100.0
        # SDK axes are forward, right, down: flip y and z of the REP-103 vectors.
        vgx, vgy, vgz = v[:, 0] * scale, -v[:, 1] * scale, -v[:, 2] * scale

        acc_body = to_body(physics.acc[rows], yaw)
        airborne = physics.flying()[rows]
        # A multicopter tilts to accelerate: nose down (pitch < 0) to speed up forwards,
        # right side down (roll > 0) to speed up to the right.
        pitch = -np.degrees(np.arctan2(acc_body[:, 0], GRAVITY)) + pitch_n
        roll = np.degrees(np.arctan2(-acc_body[:, 1], GRAVITY)) + roll_n
        pitch = np.where(airborne, pitch, 0.0)
        roll = np.where(airborne, roll, 0.0)
        agx = acc_body[:, 0] / GRAVITY * 1000.0 + agx_n
        agy = -acc_body[:, 1] / GRAVITY * 1000.0 + agy_n
        agz = -(1000.0 + acc_body[:, 2] / GRAVITY * 1000.0) + agz_n

        z = np.maximum(pos[:, 2], 0.0)
        h = z * 100.0
        tof = z * 100.0 + TOF_GROUND_CM + tof_n
        tof = np.where(tof > TOF_MAX_CM, TOF_OUT_OF_RANGE, np.maximum(tof, 0.0))
        baro = p.baro_base_m + z + baro_n
        yaw_cw = wrap_deg(-yaw)  # the SDK's yaw: clockwise positive
        templ = np.floor(power.temperature[rows])
        temph = templ + 2.0
        tim = np.floor(power.motor_time[rows])

        columns = {
            "pitch": pitch,
            "roll": roll,
            "yaw": yaw_cw,
            "vgx": vgx,
            "vgy": vgy,
            "vgz": vgz,
            "templ": templ,
            "temph": temph,
            "tof": tof,
            "h": h,
            "bat": power.battery[rows],
            "baro": baro * 100.0,
            "time": tim,
            "agx": agx,
            "agy": agy,
            "agz": agz,
        }
        # One round of the stacked columns (baro to cm, which is numpy's round to 2 decimals) and one
        # tolist() are far cheaper than a call per column and indexing numpy scalars per drone.
        table = np.round(np.stack([columns[k] for k in sdk.STATE_FIELDS], axis=1))
        table[:, BARO_COLUMN] /= 100.0
        return [dict(zip(sdk.STATE_FIELDS, row)) for row in table.tolist()]

    def _noise(self, n: int, sigmas: Sequence[tuple[float, int]]) -> list[np.ndarray]:
        """Gaussian noise of `n` drones for each (sigma, width) in order, zeros where sigma is 0.

        One draw for all: the generator fills it in order, so each block holds what a draw of its
        own would (numpy's per-call overhead, not the sampling, is what a draw costs for a few drones).
        """
        live = self.p.noise
        total = sum(n * width for sigma, width in sigmas if live and sigma > 0)
        flat = self.rng.standard_normal(total) if total else np.zeros(0)
        out: list[np.ndarray] = []
        at = 0
        for sigma, width in sigmas:
            shape = (n, width) if width > 1 else (n,)
            if not (live and sigma > 0):
                out.append(np.zeros(shape))
                continue
            out.append(flat[at : at + n * width].reshape(shape) * sigma)
            at += n * width
        return out

    def datagram(self, values: dict[str, float]) -> bytes:
        return sdk.format_state_text(values, mission_pad=self.p.mission_pad)
