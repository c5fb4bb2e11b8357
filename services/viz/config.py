"""The `[viz]` config section."""

from __future__ import annotations

from pydantic import Field

from common.config import Section

DEFAULT_PORT = 8765  # the Foxglove app's default WebSocket port


class VizConfig(Section):
    host: str = "127.0.0.1"  # the WebSocket server binds here; loopback unless asked otherwise
    port: int = Field(DEFAULT_PORT, ge=0, le=65535)  # 0: any free port (tests)
    trail_points: int = Field(300, ge=2, le=10_000)  # poses kept in each drone's trail
    scene_hz: float = Field(2.0, gt=0.0, le=20.0)  # trail and truth scene updates per drone per second
    status_poll_s: float = Field(1.0, gt=0.0, le=60.0)  # the driver status is a queryable: asked this often
    # Per client: the SDK drops the oldest message when this fills. 50 drones at 10 Hz make
    # about 2000 messages/s, so 16384 holds several seconds of a client that lags.
    backlog: int = Field(16384, ge=64, le=1_000_000)
    map: str | None = None  # GeoJSON map (docs/map.md): fence, obstacles and pads drawn in the scene
