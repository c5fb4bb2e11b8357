"""The twin's own query replies: the full twin state and the trajectory (the pose is common.models.Pose)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict

from common.models import FlightState, Pose, StateFrame
from services.twin.recording import TrajectoryRow


class FreshnessInfo(BaseModel):
    model_config = ConfigDict(extra="forbid")

    stale: bool
    age_s: float | None  # since the last state frame arrived, None before the first
    stale_after_s: float
    times_stale: int  # stale spells so far
    frames: int  # state frames received


class TwinState(BaseModel):
    """Answer of tello/<id>/twin/state: everything the twin knows about one drone."""

    model_config = ConfigDict(extra="forbid")

    id: str
    t: float  # Unix s, when the answer was made
    pose: Pose
    flight_state: FlightState
    phase: Literal["ground", "takeoff", "air", "landing"]
    stale: bool
    freshness: FreshnessInfo
    battery: int | None  # %
    templ: int | None  # deg C, lowest motor-board temperature
    temph: int | None  # deg C, highest
    height_sigma: float  # m, 1-sigma of z
    baro_bias: float  # m, baro reading minus estimated z
    distance_m: float  # flown since the twin started (Euclidean, 3D)
    speed_cm_s: float  # the drone's flight speed for moves: the config's until the drone answers one
    recording: str | None  # trajectory file being written, None when not recording
    last_cmd: str | None  # last command seen on tello/<id>/cmd
    last_frame: StateFrame | None  # the last raw state frame


class TrajectoryReply(BaseModel):
    """Answer of tello/<id>/twin/trajectory: the current (or last) recording, or its last N points."""

    model_config = ConfigDict(extra="forbid")

    id: str
    t: float
    file: str | None
    active: bool
    points: list[TrajectoryRow]
