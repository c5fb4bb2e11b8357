"""The `[sim]` config section: addresses, conventions of the state datagram, and the model's constants."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from common import addressing
from common.config import Section
from common.pads import PadLayout
from services.sim.camera import CameraParams
from services.sim.drone import DroneParams
from services.sim.pads import PadParams
from services.sim.physics import PhysicsParams
from services.sim.power import PowerParams
from services.sim.scene import Room
from services.sim.sensors import SensorParams
from services.sim.world import WorldParams


class SimConfig(Section):
    ip: str = addressing.SIM_BASE_IP  # drone number n binds drone_address(ip, n)
    drone_ip: list[str] | None = None  # station mode: one address per drone, in the order of the ids
    port: int = Field(default=addressing.TELLO_CMD_PORT, ge=1, le=65535)
    state_port: int = Field(default=addressing.TELLO_STATE_PORT, ge=1, le=65535)
    video_port: int = Field(default=addressing.TELLO_VIDEO_PORT, ge=1, le=65535)  # where streamon sends
    camera_width: int = Field(default=960, ge=16, le=1920, multiple_of=2)  # the real Tello: 960x720
    camera_height: int = Field(default=720, ge=16, le=1440, multiple_of=4)
    camera_fps: float = Field(default=30.0, gt=0.0, le=60.0)
    camera_gop: int = Field(default=30, ge=1, le=600)  # frames between key frames
    # Flying area seen by the camera: x, y, height, m, centred on the origin; a map's fence replaces it.
    room: tuple[float, float, float] = (8.0, 8.0, 3.0)
    interface: list[str] | None = None  # one per drone: every drone at `ip`, bound to its interface
    seed: int = 0
    mission_pad: bool = False  # a Tello EDU: mission-pad commands, state prefixed with mid/x/y/z/mpry
    # Pad detection (the layout is the shared [pads] section): height band over the pad, camera cone.
    pad_min_height: float = Field(default=0.3, ge=0.0, le=5.0)
    pad_max_height: float = Field(default=1.2, gt=0.0, le=5.0)
    pad_fov_deg: float = Field(default=60.0, gt=0.0, lt=180.0)
    pad_noise_cm: float = Field(default=2.0, ge=0.0, le=50.0)  # 1-sigma per coordinate of a fix
    pad_miss: float = Field(default=0.05, ge=0.0, le=1.0)  # probability that one detection finds nothing
    noise: bool = True  # sensor noise, hover jitter and slow drift; False for determinism
    velocity_unit: Literal["dm/s", "cm/s"] = "dm/s"
    velocity_frame: Literal["body", "world"] = "body"
    drift: tuple[float, float] = (0.0, 0.0)  # wind, world frame m/s (x, y)
    slow_drift_mps: float = Field(default=0.003, ge=0.0, le=1.0)  # 1-sigma of the wandering drift
    jitter_mps: float = Field(default=0.01, ge=0.0, le=1.0)  # 1-sigma of the hover wobble
    state_hz: float = Field(default=10.0, gt=0.0, le=100.0)
    physics_hz: float = Field(default=50.0, gt=0.0, le=1000.0)
    accel: float = Field(default=2.0, gt=0.0)
    yaw_rate: float = Field(default=90.0, gt=0.0)
    takeoff_height: float = Field(default=0.8, gt=0.2, le=3.0)
    rc_speed: float = Field(default=1.0, gt=0.0)
    rc_yaw_rate: float = Field(default=100.0, gt=0.0)
    watchdog_s: float = Field(default=15.0, gt=0.0)
    battery_start: float = Field(default=100.0, ge=0.0, le=100.0)
    flight_minutes: float = Field(default=12.0, gt=0.0)
    land_battery_pct: float = Field(default=1.0, ge=0.0, le=100.0)
    baro_base_m: float = 100.0
    map: str | None = None  # GeoJSON map (docs/map.md): start points, obstacles and walls to collide with
    drone_radius_m: float = Field(default=0.1, gt=0.0, le=1.0)  # the body that collides
    crash_speed_mps: float = Field(default=0.8, gt=0.0)  # a faster hit cuts the motors

    def camera_params(self) -> CameraParams:
        return CameraParams(
            width=self.camera_width,
            height=self.camera_height,
            fps=self.camera_fps,
            gop=self.camera_gop,
            room=Room(*self.room),
        )

    @field_validator("interface", mode="before")
    @classmethod
    def _one_or_list(cls, v: object) -> object:
        return [v] if isinstance(v, str) else v

    def world_params(self, pads: PadLayout | None = None) -> WorldParams:
        return WorldParams(
            pads=pads or PadLayout(),
            pad=PadParams(
                min_height=self.pad_min_height,
                max_height=self.pad_max_height,
                fov_deg=self.pad_fov_deg,
                noise_cm=self.pad_noise_cm,
                miss=self.pad_miss,
            ),
            physics=PhysicsParams(
                accel=self.accel,
                yaw_rate=self.yaw_rate,
                jitter=self.jitter_mps if self.noise else 0.0,
                slow_drift=self.slow_drift_mps if self.noise else 0.0,
            ),
            power=PowerParams(battery_start=self.battery_start, flight_minutes=self.flight_minutes),
            sensors=SensorParams(
                velocity_unit=self.velocity_unit,
                velocity_frame=self.velocity_frame,
                mission_pad=self.mission_pad,
                noise=self.noise,
                baro_base_m=self.baro_base_m,
            ),
            drone=DroneParams(
                takeoff_height=self.takeoff_height,
                rc_speed=self.rc_speed,
                rc_yaw_rate=self.rc_yaw_rate,
                watchdog_s=self.watchdog_s,
                land_battery_pct=self.land_battery_pct,
                state_port=self.state_port,
                video_port=self.video_port,
            ),
            seed=self.seed,
            wind=self.drift,
            drone_radius=self.drone_radius_m,
            crash_speed=self.crash_speed_mps,
        )
