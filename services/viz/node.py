"""The Zenoh edge of the viewer bridge: fleet keys in, the Foxglove WebSocket server out.

Each callback is one line into the pure FleetScene; every publication leaves through apply(),
which creates a topic's channel the first time it is used.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import foxglove
import zenoh
from foxglove.channels import (
    CompressedVideoChannel,
    FrameTransformChannel,
    LogChannel,
    PoseInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import CompressedVideo, FrameTransform, Log, PoseInFrame, SceneUpdate
from pydantic import BaseModel

from common import codec, keys
from common.config import ConfigError
from common.models import DriverStatus, Event, Pose, RrnRoute, RrnStatus, SimTruth, StateFrame, VideoFrame
from common.service import BackgroundSession
from common.session import guarded
from services.viz.config import VizConfig
from services.viz.scene import SCENE_TOPIC, FleetScene, JsonMessage, Publication

if TYPE_CHECKING:  # shapely loads only in a bridge given a map
    from common.worldmap import WorldMap

log = logging.getLogger(__name__)

M = TypeVar("M", bound=BaseModel)

_TYPED: dict[type, Callable[..., Any]] = {
    PoseInFrame: PoseInFrameChannel,
    FrameTransform: FrameTransformChannel,
    SceneUpdate: SceneUpdateChannel,
    Log: LogChannel,
    CompressedVideo: CompressedVideoChannel,
}


class VizNode:
    """One Foxglove server for every served drone."""

    def __init__(
        self, ids: list[str], cfg: VizConfig, zenoh_arg: str | None, worldmap: WorldMap | None = None
    ):
        self.ids = frozenset(ids)
        self.cfg = cfg
        self.worldmap = worldmap
        self.scene = FleetScene(trail_points=cfg.trail_points, scene_hz=cfg.scene_hz)
        self._bg = BackgroundSession(zenoh_arg, "viz", on_open=self._declare, on_close=self._undeclare)
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name="tello-viz",
                host=cfg.host,
                port=cfg.port,
                context=self.context,
                message_backlog_size=cfg.backlog,
            )
        except RuntimeError as exc:
            raise ConfigError(
                f"cannot serve Foxglove on {cfg.host}:{cfg.port} ({exc}); pick another --viz-port"
            ) from None
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()  # Zenoh calls back on several threads; the scene is one state
        self._declared: list[zenoh.Subscriber | zenoh.LivelinessToken] = []
        log.info("viz serving %d drone(s) on ws://%s:%d", len(self.ids), cfg.host, self.server.port)

    def run(self, stop: threading.Event) -> None:
        """Serve until `stop` is set, asking the drivers' status every `status_poll_s`.

        The map is sent as often: the WebSocket server keeps no message for a client that joins late.
        """
        self._bg.start()
        try:
            self.publish_map()
            while not stop.wait(self.cfg.status_poll_s):
                self.publish_map()
                session = self._bg.session
                if session is not None:
                    self.poll_driver_status(session)
        finally:
            self.close()

    def close(self) -> None:
        self._bg.close()
        self.server.stop()
        log.info("viz stopped")

    def _declare(self, session: zenoh.Session) -> None:
        self._declared = [
            self._listen(session, keys.twin_pose, Pose, self.scene.on_pose),
            self._listen(session, keys.state, StateFrame, self.scene.on_state),
            self._listen(session, keys.events, Event, self.scene.on_event),
            self._listen(session, keys.sim_truth, SimTruth, self.scene.on_truth),
            self._listen(session, keys.rrn_status, RrnStatus, self.scene.on_rrn_status),
            self._listen(session, keys.rrn_route, RrnRoute, self.scene.on_route),
            self._listen(session, keys.video, VideoFrame, self.scene.on_video),
        ]
        self._declared += [session.liveliness().declare_token(keys.alive(i, "viz")) for i in sorted(self.ids)]

    def _undeclare(self, session: zenoh.Session) -> None:
        declared, self._declared = self._declared, []
        for d in declared:
            d.undeclare()

    def _listen(
        self,
        session: zenoh.Session,
        key_of: Callable[[str], str],
        model: type[M],
        into: Callable[[M], list[Publication]],
    ) -> zenoh.Subscriber:
        key = key_of(keys.ANY)

        def on_sample(sample: zenoh.Sample) -> None:
            msg = codec.decode(sample.payload.to_bytes(), model)
            if getattr(msg, "id", None) in self.ids:
                self.apply(into, msg)

        return session.declare_subscriber(key, guarded(key, on_sample))

    def poll_driver_status(self, session: zenoh.Session) -> None:
        """The driver answers its status on a queryable; ask every drone's at once."""
        for reply in session.get(keys.driver_status(keys.ANY), timeout=self.cfg.status_poll_s):
            if reply.ok is not None:
                status = codec.decode(reply.ok.payload.to_bytes(), DriverStatus)
                if status.id in self.ids:
                    self.apply(self.scene.on_driver_status, status)

    def publish_map(self) -> None:
        if self.worldmap is None:
            return
        from services.viz.mapscene import map_scene

        now = time.time()
        pub = Publication(SCENE_TOPIC, map_scene(self.worldmap, now), int(now * 1e9))
        with self._lock:
            self._channel(pub).log(_payload(pub), log_time=pub.log_time_ns)

    def apply(self, into: Callable[[M], list[Publication]], msg: M) -> None:
        with self._lock:
            for pub in into(msg):
                self._channel(pub).log(_payload(pub), log_time=pub.log_time_ns)

    def _channel(self, pub: Publication) -> Any:
        channel = self._channels.get(pub.topic)
        if channel is None:
            m = pub.message
            if isinstance(m, JsonMessage):
                channel = foxglove.Channel(
                    pub.topic, schema=m.model.model_json_schema(), context=self.context
                )
            else:
                channel = _TYPED[type(m)](pub.topic, context=self.context)
            self._channels[pub.topic] = channel
        return channel


def _payload(pub: Publication) -> Any:
    return pub.message.data if isinstance(pub.message, JsonMessage) else pub.message
