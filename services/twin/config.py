"""The twin's config section `[twin]`: start pose and flight speed, the SDK velocity convention, tuning.

The velocity convention must match the drone (or the sim's config): the sim
defaults to integers in dm/s in the body frame (vgx forward, vgy right, vgz
down), which is how real Tellos behave.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from common.config import Section


class TwinConfig(Section):
    # Start pose in the world frame (REP-103: x forward, y left, z up, yaw CCW deg), like TelloAgent.csv.
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0

    # The thesis's TelloAgent.csv also sets the initial flight speed; its value is not printed, so the
    # default is the 0.5 m/s its experiments flew at (section 7.1). Held until the drone answers a
    # `speed x` or a `speed?`.
    speed_cm_s: int = Field(default=50, ge=10, le=100)

    velocity_unit: Literal["dm/s", "cm/s"] = "dm/s"
    # body: vgx forward, vgy right of the current heading; world: vgx along, vgy right of the power-on heading.
    velocity_frame: Literal["body", "world"] = "body"
    vgz_down: bool = True  # vgz positive when sinking (as the sim and real drones report)

    stale_after_s: float = Field(default=0.5, gt=0.0)
    check_hz: float = Field(default=10.0, gt=0.0, le=100.0)
    record_dir: str = "recordings"
    map: str | None = None  # GeoJSON map (docs/map.md): start points, and distances published with the pose
    trajectory_memory: int = Field(default=100_000, ge=1)  # points of the current recording kept for queries

    # Horizontal dead reckoning.
    max_gap_s: float = Field(default=1.0, gt=0.0)  # a longer gap between frames is integrated only this far
    velocity_sigma: float = Field(default=0.03, ge=0.0)  # m/s, 1-sigma noise of one velocity reading
    velocity_scale_sigma: float = Field(default=0.01, ge=0.0)  # relative 1-sigma scale error of vgx/vgy
    # Mission-pad fixes (the layout is the shared [pads] section).
    pad_sigma: float = Field(default=0.03, gt=0.0)  # m, 1-sigma of one fix's horizontal position
    pad_yaw_gain: float = Field(default=0.2, ge=0.0, le=1.0)  # share of a fix's heading error corrected
    pad_gate: float = Field(default=4.0, gt=0.0)  # sigmas: a fix missing by more widens the position variance
    # What no reading shows, estimated from pad fixes only, per axis: a bias of the readings that holds over
    # the flight (the optical flow over this floor, a steady wind), and a slowly wandering drift.
    bias_sigma: float = Field(default=0.03, ge=0.0)  # m/s, 1-sigma of the bias
    drift_sigma: float = Field(default=0.003, ge=0.0)  # m/s, 1-sigma of the wandering drift (the sim's)
    drift_tau_s: float = Field(default=20.0, gt=0.0)  # s, how long the wandering drift lasts

    # Height filter (z, vz, baro bias): measurement and process noise, 1-sigma.
    h_sigma: float = Field(default=0.02, gt=0.0)  # m
    tof_sigma: float = Field(default=0.02, gt=0.0)  # m
    baro_sigma: float = Field(default=0.3, gt=0.0)  # m
    vz_sigma: float = Field(default=0.05, gt=0.0)  # m/s
    accel_sigma: float = Field(default=2.0, gt=0.0)  # m/s^2, process noise of vz
    baro_bias_drift: float = Field(default=0.01, ge=0.0)  # m/sqrt(s)
    tof_offset_m: float = 0.1  # what tof reads with the drone on the ground
    tof_max_cm: int = 6553  # tof reads this when out of range

    # Flight-state classification (body-frame motion, smoothed), with hysteresis.
    move_enter: float = Field(default=0.15, gt=0.0)  # m/s
    move_exit: float = Field(default=0.08, gt=0.0)
    climb_enter: float = Field(default=0.15, gt=0.0)  # m/s
    climb_exit: float = Field(default=0.08, gt=0.0)
    turn_enter: float = Field(default=15.0, gt=0.0)  # deg/s
    turn_exit: float = Field(default=8.0, gt=0.0)
    smoothing_s: float = Field(default=0.15, ge=0.0)  # time constant of the velocity smoothing
    confirm_frames: int = Field(default=2, ge=1)  # a new state must hold this many frames
    airborne_height: float = Field(
        default=0.2, gt=0.0
    )  # m above the start height: flying without a takeoff seen
    ground_height: float = Field(default=0.1, gt=0.0)  # m: at or below this, not moving, the drone is down
    takeoff_height: float = Field(
        default=0.6, gt=0.0
    )  # m: TakingOff ends once this high and no longer rising
    command_hint_s: float = Field(default=3.0, gt=0.0)  # a takeoff seen counts this long without motion
