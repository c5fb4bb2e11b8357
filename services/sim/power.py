"""Battery, motor-on time and motor-board temperature of every simulated drone (numpy, pure)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import Field

from common.config import Section


class PowerParams(Section):
    """Battery and temperature constants; a part of the `[sim]` section (services.sim.config)."""

    battery_start: float = Field(default=100.0, ge=0.0, le=100.0)  # %
    flight_minutes: float = Field(default=12.0, gt=0.0)  # a full battery lasts this long with the motors on
    idle_drain_per_min: float = 0.1  # % per minute with the motors off (Wi-Fi, IMU)
    temp_start: float = 50.0  # deg C at power-on
    temp_motors: float = 88.0  # deg C the boards settle at with the motors on
    temp_idle: float = 62.0  # deg C they settle at powered but idle
    temp_tau_s: float = 240.0  # s, thermal time constant


class Power:
    def __init__(self, n: int, params: PowerParams):
        self.p = params
        self.battery = np.full(n, params.battery_start)
        self.motor_time = np.zeros(n)  # s, motors on
        self.temperature = np.full(n, params.temp_start)

    def step(self, dt: float, motors_on: np.ndarray) -> None:
        if dt <= 0.0:
            return
        p = self.p
        # A fleet whose motors are all on (or all off) takes scalars: numpy's per-call overhead, not
        # the arithmetic, is what this costs with a few drones.
        if motors_on.all():
            drain: float | np.ndarray = 100.0 / (p.flight_minutes * 60.0)
            settle: float | np.ndarray = p.temp_motors
            self.motor_time += dt
        elif not motors_on.any():
            drain, settle = p.idle_drain_per_min / 60.0, p.temp_idle
        else:
            drain = np.where(motors_on, 100.0 / (p.flight_minutes * 60.0), p.idle_drain_per_min / 60.0)
            settle = np.where(motors_on, p.temp_motors, p.temp_idle)
            self.motor_time += np.where(motors_on, dt, 0.0)
        self.battery = np.maximum(0.0, self.battery - drain * dt)
        self.temperature += (settle - self.temperature) * min(1.0, dt / p.temp_tau_s)

    def step_many(self, dts: Sequence[float], motors_on: np.ndarray) -> None:
        """`step(dt, motors_on)` for each of `dts` in turn, the motors as they are, in closed form:
        the battery drains linearly (floored at 0), the temperature closes on its settling value
        by a product of the steps' factors."""
        p = self.p
        total = sum(dts)
        on = 100.0 / (p.flight_minutes * 60.0)
        off = p.idle_drain_per_min / 60.0
        if motors_on.all():
            drain: float | np.ndarray = on
            settle: float | np.ndarray = p.temp_motors
            self.motor_time += total
        elif not motors_on.any():
            drain, settle = off, p.temp_idle
        else:
            drain = np.where(motors_on, on, off)
            settle = np.where(motors_on, p.temp_motors, p.temp_idle)
            self.motor_time += np.where(motors_on, total, 0.0)
        self.battery = np.maximum(0.0, self.battery - drain * total)
        kept = math.prod(1.0 - min(1.0, dt / p.temp_tau_s) for dt in dts)
        self.temperature = settle + (self.temperature - settle) * kept

    def lasts(self, seconds: float, level: float) -> bool:
        """Every battery stays at or above `level` for `seconds`, even with its motors on."""
        return float(self.battery.min()) - 100.0 / (self.p.flight_minutes * 60.0) * seconds >= level

    def set_battery(self, i: int, level: float) -> None:
        self.battery[i] = level
