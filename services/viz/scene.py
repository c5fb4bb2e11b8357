"""The pure core of the viewer bridge: the project's payloads in, Foxglove messages out.

Theory of operation:
- A topic named after a Zenoh key (`/tello/<id>/state`, ...) carries that key's payload as JSON with
  its pydantic JSON schema, so every field is a plottable series and a table row.
- Topics under `/viz/` carry Foxglove schemas: `/viz/tf` (FrameTransform world -> <id>, one per
  twin pose), `/viz/<id>/pose` (PoseInFrame in world), `/viz/scene` (SceneUpdate: each drone's
  body, locked to its frame; its trail and the sim's truth in world; the route rrn repeats or
  records, with its validation radius; the map), `/viz/log` (Log: events) and
  `/viz/<id>/camera` (CompressedVideo, format h264: each access unit of tello/<id>/video as it came,
  Annex-B with SPS and PPS in front of every key frame, which is what Foxglove's decoder wants).
- Every pose, state frame and access unit is forwarded; only the scene (trail, truth) is throttled to `scene_hz` per
  drone, because a trail is hundreds of points and the body moves with its transform anyway.
- Time stamps come from the data (pose t, frame recv_time, event t, route t), never from the bridge's
  clock; only the map, which has no time of its own, is stamped when it is sent.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CompressedVideo,
    CubePrimitive,
    FrameTransform,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point3,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from foxglove.messages import Pose as FxPose
from pydantic import BaseModel

from common import keys
from common.models import DriverStatus, Event, Pose, RrnRoute, RrnStatus, SimTruth, StateFrame, VideoFrame

WORLD = "world"
TF_TOPIC = "/viz/tf"
SCENE_TOPIC = "/viz/scene"
LOG_TOPIC = "/viz/log"

_LIVE = Color(r=0.1, g=0.6, b=1.0, a=1.0)
_STALE = Color(r=0.6, g=0.6, b=0.6, a=1.0)
_TRAIL = Color(r=0.1, g=0.6, b=1.0, a=0.8)
_TRUTH = Color(r=1.0, g=0.5, b=0.0, a=0.6)
_ROUTE = Color(r=0.9, g=0.1, b=0.9, a=1.0)
_RADIUS = Color(r=0.9, g=0.1, b=0.9, a=0.2)
_DOT = Vector3(x=0.04, y=0.04, z=0.04)
_WARN_EVENTS = frozenset({"rejected", "retried", "stale", "battery", "link"})
_ERROR_EVENTS = frozenset({"failed", "failsafe"})


def pose_topic(drone_id: str) -> str:
    return f"/viz/{keys.validate_id(drone_id)}/pose"


def camera_topic(drone_id: str) -> str:
    return f"/viz/{keys.validate_id(drone_id)}/camera"


def route_entity(drone_id: str) -> str:
    return f"{keys.validate_id(drone_id)}/route"


def mirror_topic(key: str) -> str:
    """The topic that carries a Zenoh key's payload as JSON."""
    return "/" + key


@dataclass(frozen=True)
class JsonMessage:
    """A project payload as JSON, with the JSON schema of its model."""

    model: type[BaseModel]
    data: dict[str, Any]


FoxgloveMessage = PoseInFrame | FrameTransform | SceneUpdate | Log | CompressedVideo | JsonMessage


@dataclass(frozen=True)
class Publication:
    topic: str
    message: FoxgloveMessage
    log_time_ns: int


def ns(t: float) -> int:
    return int(round(t * 1e9))


def yaw_quaternion(yaw_deg: float) -> Quaternion:
    """World-frame yaw (deg, CCW positive about z up) as a quaternion."""
    half = math.radians(yaw_deg) / 2.0
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _json(key: str, msg: BaseModel, t: float) -> Publication:
    return Publication(mirror_topic(key), JsonMessage(type(msg), msg.model_dump(mode="json")), ns(t))


@dataclass
class _Drone:
    trail: deque[tuple[float, float, float]]
    last_scene_t: float = -math.inf
    last_truth_t: float = -math.inf
    shown: tuple[bool, str] | None = None  # (stale, flight state) of the body last drawn


@dataclass
class FleetScene:
    """Every drone the bridge has heard of; each input returns the publications it causes."""

    trail_points: int = 300
    scene_hz: float = 2.0
    _drones: dict[str, _Drone] = field(default_factory=dict)

    def _drone(self, drone_id: str) -> _Drone:
        d = self._drones.get(drone_id)
        if d is None:
            d = self._drones[drone_id] = _Drone(deque(maxlen=self.trail_points))
        return d

    def on_pose(self, pose: Pose) -> list[Publication]:
        d = self._drone(pose.id)
        d.trail.append((pose.x, pose.y, pose.z))
        t = ns(pose.t)
        stamp = Timestamp.from_epoch_secs(pose.t)
        rotation = yaw_quaternion(pose.yaw)
        out = [
            _json(keys.twin_pose(pose.id), pose, pose.t),
            Publication(
                TF_TOPIC,
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=WORLD,
                    child_frame_id=pose.id,
                    translation=Vector3(x=pose.x, y=pose.y, z=pose.z),
                    rotation=rotation,
                ),
                t,
            ),
            Publication(
                pose_topic(pose.id),
                PoseInFrame(
                    timestamp=stamp,
                    frame_id=WORLD,
                    pose=FxPose(position=Vector3(x=pose.x, y=pose.y, z=pose.z), orientation=rotation),
                ),
                t,
            ),
        ]
        # A change of staleness or state is drawn at once: the one stale pose carries the last frame's t.
        looks = (pose.stale, str(pose.flight_state))
        if looks != d.shown or pose.t - d.last_scene_t >= 1.0 / self.scene_hz:
            d.last_scene_t, d.shown = pose.t, looks
            out.append(Publication(SCENE_TOPIC, self._drone_scene(pose, d, stamp), t))
        return out

    def _drone_scene(self, pose: Pose, d: _Drone, stamp: Timestamp) -> SceneUpdate:
        color = _STALE if pose.stale else _LIVE
        body = SceneEntity(
            timestamp=stamp,
            frame_id=pose.id,
            id=f"{pose.id}/body",
            frame_locked=True,
            cubes=[CubePrimitive(size=Vector3(x=0.18, y=0.18, z=0.05), color=color)],
            arrows=[
                ArrowPrimitive(
                    shaft_length=0.15, shaft_diameter=0.02, head_length=0.06, head_diameter=0.05, color=color
                )
            ],
            texts=[
                TextPrimitive(
                    pose=FxPose(position=Vector3(x=0.0, y=0.0, z=0.15), orientation=yaw_quaternion(0.0)),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=color,
                    text=f"{pose.id} {pose.flight_state.value}",
                )
            ],
        )
        trail = SceneEntity(
            timestamp=stamp,
            frame_id=WORLD,
            id=f"{pose.id}/trail",
            lines=[
                LinePrimitive(
                    type=LinePrimitiveLineType.LineStrip,
                    thickness=2.0,
                    scale_invariant=True,
                    points=[Point3(x=x, y=y, z=z) for x, y, z in d.trail],
                    color=_TRAIL,
                )
            ],
        )
        return SceneUpdate(entities=[body, trail])

    def on_truth(self, truth: SimTruth) -> list[Publication]:
        d = self._drone(truth.id)
        out = [_json(keys.sim_truth(truth.id), truth, truth.t)]
        if truth.t - d.last_truth_t >= 1.0 / self.scene_hz:
            d.last_truth_t = truth.t
            entity = SceneEntity(
                timestamp=Timestamp.from_epoch_secs(truth.t),
                frame_id=WORLD,
                id=f"{truth.id}/truth",
                spheres=[
                    SpherePrimitive(
                        pose=FxPose(
                            position=Vector3(x=truth.x, y=truth.y, z=truth.z),
                            orientation=yaw_quaternion(truth.yaw),
                        ),
                        size=Vector3(x=0.12, y=0.12, z=0.12),
                        color=_TRUTH,
                    )
                ],
            )
            out.append(Publication(SCENE_TOPIC, SceneUpdate(entities=[entity]), ns(truth.t)))
        return out

    def on_route(self, route: RrnRoute) -> list[Publication]:
        """The route as a line through its poses, a dot on each, and the validation radius as a
        translucent sphere around the point the repeat checks next; no points deletes the drawing."""
        t = ns(route.t)
        stamp = Timestamp.from_epoch_secs(route.t)
        entity_id = route_entity(route.id)
        out = [_json(keys.rrn_route(route.id), route, route.t)]
        if not route.points:
            deletion = SceneEntityDeletion(
                timestamp=stamp, type=SceneEntityDeletionType.MatchingId, id=entity_id
            )
            return [*out, Publication(SCENE_TOPIC, SceneUpdate(deletions=[deletion]), t)]
        points = [Point3(x=p.x, y=p.y, z=p.z) for p in route.points]
        spheres = [
            SpherePrimitive(pose=FxPose(position=Vector3(x=p.x, y=p.y, z=p.z)), size=_DOT, color=_ROUTE)
            for p in route.points
        ]
        if route.target is not None:
            c = route.points[route.target]
            d = 2.0 * route.validation_radius
            spheres.append(
                SpherePrimitive(
                    pose=FxPose(position=Vector3(x=c.x, y=c.y, z=c.z)),
                    size=Vector3(x=d, y=d, z=d),
                    color=_RADIUS,
                )
            )
        first = route.points[0]
        label = f"{route.id} {route.route} {route.state}"
        if route.target is not None:
            label += f" -> {route.target}/{len(points) - 1}"
        entity = SceneEntity(
            timestamp=stamp,
            frame_id=WORLD,
            id=entity_id,
            lines=[
                LinePrimitive(
                    type=LinePrimitiveLineType.LineStrip,
                    thickness=3.0,
                    scale_invariant=True,
                    points=points,
                    color=_ROUTE,
                )
            ],
            spheres=spheres,
            texts=[
                TextPrimitive(
                    pose=FxPose(position=Vector3(x=first.x, y=first.y, z=first.z + 0.2)),
                    billboard=True,
                    font_size=12.0,
                    scale_invariant=True,
                    color=_ROUTE,
                    text=label,
                )
            ],
        )
        return [*out, Publication(SCENE_TOPIC, SceneUpdate(entities=[entity]), t)]

    def on_state(self, frame: StateFrame) -> list[Publication]:
        return [_json(keys.state(frame.id), frame, frame.recv_time)]

    def on_driver_status(self, status: DriverStatus) -> list[Publication]:
        return [_json(keys.driver_status(status.id), status, status.t)]

    def on_rrn_status(self, status: RrnStatus) -> list[Publication]:
        return [_json(keys.rrn_status(status.id), status, status.t)]

    def on_video(self, frame: VideoFrame) -> list[Publication]:
        """One access unit, in the drone's frame (the camera looks along its body's x axis)."""
        video = CompressedVideo(
            timestamp=Timestamp.from_epoch_secs(frame.recv_time),
            frame_id=frame.id,
            data=frame.data,
            format="h264",
        )
        return [Publication(camera_topic(frame.id), video, ns(frame.recv_time))]

    def on_event(self, event: Event) -> list[Publication]:
        return [
            _json(keys.events(event.id), event, event.t),
            Publication(
                LOG_TOPIC,
                Log(
                    timestamp=Timestamp.from_epoch_secs(event.t),
                    level=log_level(event),
                    message=event_text(event),
                    name=event.id,
                ),
                ns(event.t),
            ),
        ]


def log_level(event: Event) -> LogLevel:
    if event.type in _ERROR_EVENTS:
        return LogLevel.Error
    if event.type in _WARN_EVENTS:
        return LogLevel.Warning
    return LogLevel.Info


def event_text(event: Event) -> str:
    """One line: the type, then whichever of the event's fields are set."""
    fields = event.model_dump(exclude={"type", "id", "t"}, exclude_none=True)
    return " ".join([event.type, *(f"{k}={v}" for k, v in fields.items())])
