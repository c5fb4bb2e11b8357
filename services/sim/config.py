"""The `[sim]` config section: addresses, rates and the camera here; the world's constants are the cores' own
sections (services.sim.world.WorldSection: physics, power, sensors, drone, pads), which it extends."""

from __future__ import annotations

from pydantic import Field, field_validator

from common import addressing
from common.pads import PadLayout
from services.sim.camera import CameraParams
from services.sim.scene import Room
from services.sim.world import WorldParams, WorldSection


class SimConfig(WorldSection):
    ip: str = addressing.SIM_BASE_IP  # drone number n binds drone_address(ip, n)
    drone_ip: list[str] | None = None  # station mode: one address per drone, in the order of the ids
    port: int = Field(default=addressing.TELLO_CMD_PORT, ge=1, le=65535)
    camera_width: int = Field(default=960, ge=16, le=1920, multiple_of=2)  # the real Tello: 960x720
    camera_height: int = Field(default=720, ge=16, le=1440, multiple_of=4)
    camera_fps: float = Field(default=30.0, gt=0.0, le=60.0)
    camera_gop: int = Field(default=30, ge=1, le=600)  # frames between key frames
    # Flying area seen by the camera: x, y, height, m, centred on the origin; a map's fence replaces it.
    room: tuple[float, float, float] = (8.0, 8.0, 3.0)
    interface: list[str] | None = None  # one per drone: every drone at `ip`, bound to its interface
    state_hz: float = Field(default=10.0, gt=0.0, le=100.0)
    physics_hz: float = Field(default=50.0, gt=0.0, le=1000.0)
    map: str | None = None  # GeoJSON map (docs/map.md): start points, obstacles and walls to collide with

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
        """The world's constants (this section itself) and the pad layout on its floor."""
        return WorldParams(self, pads or PadLayout())
