"""Pose estimation from the Tello state stream: pure (no Zenoh, no clock of its own).

Horizontal position is dead reckoning: each frame's velocity is rotated into
the world frame by that frame's yaw and integrated with the trapezoidal rule
over the true time between frames (the driver's receive times), because
frames do not arrive every 100 ms exactly. Height comes from a small Kalman
filter over (z, vz, baro bias) that fuses h, tof (when valid), baro and vgz.

A mission-pad fix (a frame whose `mid` names a pad of the layout) is an
absolute position and heading: the pad's pose in the world plus the
drone's pose in the pad's frame. From the first fix on, the horizontal estimate is
a Kalman filter over position and two velocities the readings cannot see,
per axis: a bias that holds over the flight (the optical flow over this
floor, a steady wind: large, but it does not change) and a slowly
wandering drift (an Ornstein-Uhlenbeck velocity, small, as the sim's). A
run of fixes averages their noise down instead of following the last one,
and what is learnt while a pad is in view keeps being corrected after it
leaves. Only the wander may change quickly, and it is small, so a short
burst of fixes off the same way (the noise of the sim's fixes is
independent per detection, but a 1.7-sigma run of three happens) is not
read as a velocity that then carries the estimate through a fix-less
stretch; the wander's share of what is learnt decays with its correlation
time. A fix the filter finds implausible (far beyond its variance) means
the model was wrong, not the fix: the position variance is widened to the
miss and the fix is taken almost whole. The heading takes a fixed share of
each fix's yaw error (the drone's yaw drifts on a real Tello). Without a
fix nothing observes the drift, so until the first one it is not
modelled: dead reckoning and its variance are as without pads.

ThesisEstimator is the thesis's horizontal estimate (section 6.2.3,
equations 6.1-6.6), kept as the baseline the twin is measured against; the
twin does not use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from common.angles import wrap_deg
from common.models import FlightState, StateFrame
from common.pads import PadLayout, PadPose
from services.twin.config import TwinConfig

_UNIT = {"dm/s": 0.1, "cm/s": 0.01}
_MILLI_G = 9.80665 / 1000.0  # agx/agy are in 0.001 g
MOVING = frozenset(
    {
        FlightState.MOVING_FORWARDS,
        FlightState.MOVING_BACKWARDS,
        FlightState.MOVING_LEFT,
        FlightState.MOVING_RIGHT,
        FlightState.RISING,
        FlightState.SINKING,
        FlightState.ROTATING_CW,
        FlightState.ROTATING_CCW,
    }
)


class Estimate(NamedTuple):
    """One frame's estimate; a NamedTuple, immutable as a frozen dataclass at a third of its cost to build."""

    t: float  # Unix s, the frame's receive time
    x: float  # world frame, m
    y: float
    z: float
    yaw: float  # world, deg CCW positive
    vx: float  # world frame, m/s
    vy: float
    vz: float  # up positive
    v_forward: float  # body frame, m/s
    v_left: float
    vz_reading: float  # m/s up, as the frame reported it (vz is the filter's)
    yaw_rate: float  # deg/s, CCW positive, between the last two frames
    height: float  # m above the start height
    sigma_xy: float  # 1-sigma horizontal position uncertainty, m
    sigma_z: float  # 1-sigma height uncertainty, m
    baro_bias: float  # m: baro reading minus z
    distance: float  # m flown (Euclidean, 3D) since the start
    fix_t: float | None = None  # receive time of the last mission-pad fix, None if none yet


class HeightFilter:
    """Kalman filter over s = (z, vz, baro bias), with one scalar update per measurement.

    Plain floats, not numpy: on a 3-state filter numpy's per-call overhead
    costs several times the arithmetic, and one twin process runs this for
    every frame of every drone (2000 frames/s for 200 drones).
    """

    def __init__(self, cfg: TwinConfig, z0: float):
        self._cfg = cfg
        self._z0 = z0
        self.s = (z0, 0.0, 0.0)
        # The symmetric covariance as its six entries: p00 p01 p02 p11 p12 p22.
        self.P = (0.01**2, 0.0, 0.0, 0.1**2, 0.0, 100.0**2)
        self._baro_seeded = False

    @property
    def var_z(self) -> float:
        return self.P[0]

    def predict(self, dt: float) -> None:
        """s <- F s, P <- F P F' + Q with F = [[1, dt, 0], [0, 1, 0], [0, 0, 1]]."""
        if dt <= 0.0:
            return
        qa = self._cfg.accel_sigma**2
        z, v, b = self.s
        p00, p01, p02, p11, p12, p22 = self.P
        self.s = (z + dt * v, v, b)
        self.P = (
            p00 + 2.0 * dt * p01 + dt * dt * p11 + qa * dt**4 / 4.0,
            p01 + dt * p11 + qa * dt**3 / 2.0,
            p02 + dt * p12,
            p11 + qa * dt * dt,
            p12,
            p22 + self._cfg.baro_bias_drift**2 * dt,
        )

    def update(self, h: tuple[float, float, float], value: float, sigma: float) -> None:
        """A scalar measurement value = h . s + noise(sigma)."""
        h0, h1, h2 = h
        z, v, b = self.s
        p00, p01, p02, p11, p12, p22 = self.P
        a0 = p00 * h0 + p01 * h1 + p02 * h2  # P h
        a1 = p01 * h0 + p11 * h1 + p12 * h2
        a2 = p02 * h0 + p12 * h1 + p22 * h2
        var = h0 * a0 + h1 * a1 + h2 * a2 + sigma * sigma
        k0, k1, k2 = a0 / var, a1 / var, a2 / var
        innovation = value - (h0 * z + h1 * v + h2 * b)
        self.s = (z + k0 * innovation, v + k1 * innovation, b + k2 * innovation)
        self.P = (p00 - k0 * a0, p01 - k0 * a1, p02 - k0 * a2, p11 - k1 * a1, p12 - k1 * a2, p22 - k2 * a2)

    def measure(self, frame: StateFrame, vz_up: float, airborne: bool) -> None:
        cfg = self._cfg
        if not self._baro_seeded:
            z = self._z0 + frame.h / 100.0 if frame.h > 0 else self.s[0]  # started in the air: trust h
            self.s = (z, self.s[1], frame.baro - z)
            self.P = (*self.P[:5], cfg.baro_sigma**2)
            self._baro_seeded = True
        z_row, vz_row = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
        if airborne or frame.h > 0:
            self.update(vz_row, vz_up, cfg.vz_sigma)
            self.update(z_row, self._z0 + frame.h / 100.0, cfg.h_sigma)
            if airborne and frame.tof < cfg.tof_max_cm:
                self.update(z_row, self._z0 + frame.tof / 100.0 - cfg.tof_offset_m, cfg.tof_sigma)
        else:
            # Not flying and h says down: the height is known; this is when the baro bias is learnt best.
            self.update(z_row, self._z0, 0.005)
            self.update(vz_row, 0.0, 0.01)
        self.update((1.0, 0.0, 1.0), frame.baro, cfg.baro_sigma)


class PoseEstimator:
    """Feed it every state frame in arrival order; it returns the pose estimate after each."""

    def __init__(self, cfg: TwinConfig, pads: PadLayout | None = None):
        self._cfg = cfg
        self._pads = pads or PadLayout()
        self._yaw_offset = 0.0  # deg: what pad fixes have learnt of the drone's heading error
        self._fix_t: float | None = None
        self._unit = _UNIT[cfg.velocity_unit]
        self._x = cfg.x
        self._y = cfg.y
        self._var_xy = 0.0  # per axis, of the position
        # What the readings do not show (m/s, world, per axis): a bias that holds over the flight and a
        # wandering drift. Their covariances with the position and each other are the same on both axes.
        self._bias = (0.0, 0.0)
        self._drift = (0.0, 0.0)
        self._modelled = False  # until the first fix: before it nothing can observe bias or drift
        self._cov_xb = self._cov_xd = self._cov_bd = 0.0
        self._var_b = self._var_d = 0.0
        self._path_xy = 0.0
        self._distance = 0.0
        self._height = HeightFilter(cfg, cfg.z)
        self._last_t: float | None = None
        self._last_vw: tuple[float, float] = (0.0, 0.0)
        self._last_yaw: float | None = None
        self._yaw_rate = 0.0
        self.last: Estimate | None = None

    def _world_yaw(self, tello_yaw: float) -> float:
        return wrap_deg(self._cfg.yaw - tello_yaw + self._yaw_offset)

    def _pad_fix(self, frame: StateFrame) -> PadPose | None:
        """The world pose (x, y, yaw) that the frame's pad fix gives, None without one."""
        if frame.mid is None or frame.mid < 1 or frame.pad_x is None or frame.pad_y is None:
            return None
        pad = self._pads.get(f"m{frame.mid}")
        if pad is None:
            return None  # a pad that is not in the layout says nothing about the world
        # mpry's yaw is clockwise; without mpry the fix has a position only (yaw NaN).
        yaw_in_pad = -float(frame.mpry[2]) if frame.mpry is not None else math.nan
        return pad.to_world(PadPose(frame.pad_x / 100.0, frame.pad_y / 100.0, yaw_in_pad))

    def _predict_drift(self, dt: float) -> tuple[float, float]:
        """Carry bias and drift over dt (position, then the drift's OU decay); the position change they make.

        Per axis the state is (position, bias, drift) with F = [[1, dt, dt], [0, 1, 0], [0, 0, a]]: the
        bias holds, the drift's prediction decays towards zero with its correlation time while its
        variance grows back to drift_sigma^2.
        """
        if not self._modelled or dt <= 0.0:
            return 0.0, 0.0
        a = math.exp(-dt / self._cfg.drift_tau_s)
        dx = (self._bias[0] + self._drift[0]) * dt
        dy = (self._bias[1] + self._drift[1]) * dt
        pxb, pxd, pbb, pbd, pdd = self._cov_xb, self._cov_xd, self._var_b, self._cov_bd, self._var_d
        row_b = pxb + dt * (pbb + pbd)  # (F P) row 0, columns b and d
        row_d = pxd + dt * (pbd + pdd)
        self._var_xy += dt * (pxb + pxd) + dt * (row_b + row_d)
        self._cov_xb = row_b
        self._cov_xd = a * row_d
        self._cov_bd = a * pbd
        self._var_d = a * a * pdd + self._cfg.drift_sigma**2 * (1.0 - a * a)
        self._drift = (a * self._drift[0], a * self._drift[1])
        return dx, dy

    def _fuse(self, fix: PadPose, t: float, yaw_w: float) -> None:
        cfg = self._cfg
        if not self._modelled:
            self._modelled = True
            self._var_b = cfg.bias_sigma**2
            self._var_d = cfg.drift_sigma**2
        r = cfg.pad_sigma**2
        # The scale error so far is part of what the fix corrects: into the variance, and its path starts again.
        var = self._var_xy + (cfg.velocity_scale_sigma * self._path_xy) ** 2
        self._path_xy = 0.0
        ix, iy = fix.x - self._x, fix.y - self._y
        miss2 = ix * ix + iy * iy
        if miss2 > cfg.pad_gate**2 * 2.0 * (var + r):
            var = max(var, miss2)  # the wind (or a fault) carried the drone further than the model allows
        s = var + r
        gain, gain_b, gain_d = var / s, self._cov_xb / s, self._cov_xd / s
        self._x += gain * ix
        self._y += gain * iy
        self._bias = (self._bias[0] + gain_b * ix, self._bias[1] + gain_b * iy)
        self._drift = (self._drift[0] + gain_d * ix, self._drift[1] + gain_d * iy)
        pxb, pxd = self._cov_xb, self._cov_xd
        self._var_b -= gain_b * pxb
        self._cov_bd -= gain_b * pxd
        self._var_d -= gain_d * pxd
        self._cov_xb = (1.0 - gain) * pxb
        self._cov_xd = (1.0 - gain) * pxd
        self._var_xy = (1.0 - gain) * var
        if not math.isnan(fix.yaw):
            self._yaw_offset = wrap_deg(self._yaw_offset + cfg.pad_yaw_gain * wrap_deg(fix.yaw - yaw_w))
        self._fix_t = t

    def _velocities(self, frame: StateFrame, yaw_w: float) -> tuple[float, float, float, float, float]:
        """World (vx, vy), body (forward, left) and vz up, in m/s."""
        a = frame.vgx * self._unit
        b = -frame.vgy * self._unit  # the SDK's y points right; ours points left
        vz = (-frame.vgz if self._cfg.vgz_down else frame.vgz) * self._unit
        psi = math.radians(yaw_w)
        c, s = math.cos(psi), math.sin(psi)
        if self._cfg.velocity_frame == "body":
            return c * a - s * b, s * a + c * b, a, b, vz
        # World-frame readings are along the power-on heading; our x axis is the configured start yaw.
        psi0 = math.radians(self._cfg.yaw)
        vx = math.cos(psi0) * a - math.sin(psi0) * b
        vy = math.sin(psi0) * a + math.cos(psi0) * b
        return vx, vy, c * vx + s * vy, -s * vx + c * vy, vz

    def update(self, frame: StateFrame, airborne: bool) -> Estimate:
        """Integrate one frame. `airborne` (from the flight-state classifier) gates the tof reading."""
        cfg = self._cfg
        yaw_w = self._world_yaw(frame.yaw)
        vx, vy, vf, vl, vz = self._velocities(frame, yaw_w)
        if not airborne and frame.h <= 0:
            vx = vy = vf = vl = 0.0  # a drone standing on the ground does not move: its readings are noise
        dt = 0.0 if self._last_t is None else frame.recv_time - self._last_t
        if self._last_t is not None and dt <= 0.0:
            dt = 0.0  # out of order or duplicate time: nothing to integrate, keep the newest velocity
        if dt > cfg.max_gap_s:
            # Across a long gap the motion is unknown: integrate what we can vouch for, widen the rest.
            lost = dt - cfg.max_gap_s
            self._var_xy += (max(math.hypot(vx, vy), math.hypot(*self._last_vw)) * lost) ** 2
            dt = cfg.max_gap_s
        dx = 0.5 * (self._last_vw[0] + vx) * dt
        dy = 0.5 * (self._last_vw[1] + vy) * dt
        step = math.hypot(dx, dy)
        if step > 0.0:
            # Reading noise adds up like a random walk; a scale error grows with the path, in step.
            self._var_xy += (cfg.velocity_sigma * dt) ** 2
            self._path_xy += step
        if airborne or frame.h > 0:
            drift_x, drift_y = self._predict_drift(dt)
            dx += drift_x
            dy += drift_y
        self._x += dx
        self._y += dy

        fix = self._pad_fix(frame)
        if fix is not None:
            self._fuse(fix, frame.recv_time, yaw_w)
            yaw_w = self._world_yaw(frame.yaw)

        z_before = self._height.s[0]
        self._height.predict(dt)
        self._height.measure(frame, vz, airborne)
        z = self._height.s[0]
        self._distance += math.sqrt(dx * dx + dy * dy + (z - z_before) ** 2)

        if self._last_yaw is not None and dt > 0.0:
            self._yaw_rate = wrap_deg(yaw_w - self._last_yaw) / dt
        self._last_yaw = yaw_w
        if dt > 0.0 or self._last_t is None:
            self._last_t = frame.recv_time
        self._last_vw = (vx, vy)

        self.last = Estimate(
            t=frame.recv_time,
            x=self._x,
            y=self._y,
            z=z,
            yaw=yaw_w,
            vx=vx,
            vy=vy,
            vz=self._height.s[1],
            v_forward=vf,
            v_left=vl,
            vz_reading=vz,
            yaw_rate=self._yaw_rate,
            height=z - cfg.z,
            sigma_xy=math.sqrt(self._var_xy + (cfg.velocity_scale_sigma * self._path_xy) ** 2),
            sigma_z=math.sqrt(max(0.0, self._height.var_z)),
            baro_bias=self._height.s[2],
            distance=self._distance,
            fix_t=self._fix_t,
        )
        return self.last


@dataclass
class ThesisEstimator:
    """The thesis's dead reckoning, equations 6.1-6.6 as written, in our world frame (x forward at the start, y left).

    Per frame, only while the flight state is a moving one:
    t_diff = t_curr - t_prev (6.1); v_x = a_x t_diff + vel_x, v_y = a_y t_diff + vel_y (6.2, 6.3), body
    frame, SDK axes (x forward, y right); the direction of flight is the angle of (v_x, v_y) from the nose,
    clockwise, plus the bearing from yaw, mod 360 (6.4); d = |v_x| + |v_y| (6.5) scaled by `scale` (6.6:
    d / 10); a d of at most `min_distance` is dropped, a longer one moves the agent by d that way.
    The thesis states no units for 6.6: with speeds in m/s its 1/10 is the distance flown in the Tello's
    nominal 100 ms between frames, whatever the real gap (t_diff enters only the acceleration term).
    It gives no value for the minimum distance either: ours, 5 mm, is half a 0.1 m/s reading's step.
    """

    velocity_unit: Literal["dm/s", "cm/s"] = "dm/s"
    x: float = 0.0
    y: float = 0.0
    start_yaw: float = 0.0  # world, deg CCW (TwinConfig.yaw)
    scale: float = 0.1
    min_distance: float = 0.005  # m
    _t_prev: float | None = None

    def update(self, frame: StateFrame, state: FlightState) -> tuple[float, float]:
        if frame.recv_time == self._t_prev:
            return self.x, self.y  # the thesis twins only a new state (Fig. 6.6: a repeated ts is skipped)
        t_prev, self._t_prev = self._t_prev, frame.recv_time
        if t_prev is None or state not in MOVING:
            return self.x, self.y  # the first frame only starts the clock of 6.1
        t_diff = frame.recv_time - t_prev  # 6.1
        unit = _UNIT[self.velocity_unit]
        v_x = frame.agx * _MILLI_G * t_diff + frame.vgx * unit  # 6.2
        v_y = frame.agy * _MILLI_G * t_diff + frame.vgy * unit  # 6.3
        dir_frame = math.degrees(math.atan2(v_y, v_x)) % 360.0  # clockwise from the nose
        bearing = (frame.yaw - self.start_yaw) % 360.0  # clockwise from world +x
        dir_world = math.radians((dir_frame + bearing) % 360.0)  # 6.4
        d = (abs(v_x) + abs(v_y)) * self.scale  # 6.5, 6.6
        if d > self.min_distance:
            self.x += d * math.cos(dir_world)
            self.y -= d * math.sin(dir_world)  # clockwise is towards -y
        return self.x, self.y
