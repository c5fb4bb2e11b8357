"""The twin's Zenoh edge: one process serves many drone ids.

Listens to tello/<id>/state, /cmd, /events and /twin/record; publishes the pose
on every frame and the stale/fresh and recording events; answers
twin/pose, twin/state and twin/trajectory on each drone's concrete key, so
that `tello/*/twin/pose` gets one reply per drone.

A few ids get a subscriber and queryable each, their callbacks run on Zenoh's
receiving thread and publish from it: one drone's pose leaves with no thread
hand-over. A fleet shares wildcard declarations filtered by id, which is
cheaper than hundreds of them, and its streams come through one BatchIntake,
handled in batches on one thread and published in bursts.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import msgpack
import zenoh
from pydantic import ValidationError

from common import codec, keys
from common.intake import BatchIntake
from common.models import Event, Pose, StateFrame
from common.pads import PadLayout
from common.service import BackgroundSession
from common.session import (
    guarded,
    in_arrival_order,
    msgpack_publisher,
    put_quietly,
    query_param,
    reply_msg,
)
from services.twin.config import TwinConfig
from services.twin.recording import Recorder
from services.twin.twin import DroneTwin

if TYPE_CHECKING:  # shapely loads only in a process given a map
    from common.worldmap import WorldMap

log = logging.getLogger(__name__)

PER_ID_LIMIT = 16  # above this many ids, one wildcard declaration per key serves them all
SERVICE = "twin"


class Publishers(NamedTuple):
    """One drone's declared publishers."""

    pose: zenoh.Publisher
    events: zenoh.Publisher


class TwinNode:
    """Every served drone's DroneTwin, wired to Zenoh once the background session opens."""

    def __init__(
        self,
        ids: list[str],
        cfg: TwinConfig,
        zenoh_arg: str | None,
        pads: PadLayout | None = None,
        worldmap: WorldMap | None = None,
    ):
        self._cfg = cfg
        record_dir = Path(cfg.record_dir)
        self.twins: dict[str, DroneTwin] = {
            i: DroneTwin(i, cfg, Recorder(record_dir, i, cfg.trajectory_memory), pads=pads, worldmap=worldmap)
            for i in ids
        }
        self._session: zenoh.Session | None = None
        self._intake: BatchIntake | None = None
        self._publishers: dict[str, Publishers] = {}
        self._declared: list[zenoh.Subscriber | zenoh.Queryable | zenoh.LivelinessToken] = []
        self._stream_handlers: dict[str, Callable[[DroneTwin, bytes], None]] = {
            "state": self._on_state,
            "cmd": self._on_cmd,
            "events": self._on_event,
        }
        self._bg = BackgroundSession(zenoh_arg, SERVICE, on_open=self._declare, on_close=self._undeclare)

    def run(self, stop: threading.Event) -> None:
        """Serve until `stop` is set, checking freshness when a twin may have gone stale; then close."""
        self._bg.start()
        try:
            while not stop.wait(self._next_check()):
                self.check()
        finally:
            self.close()

    def _next_check(self) -> float:
        """Seconds until the earliest moment a twin can go stale, but at least 1 / check_hz.

        Waiting for that moment instead of polling wakes the twin about twice a second, not
        check_hz times, while frames flow; staleness is still seen within 1 / check_hz of it.
        """
        period = 1.0 / self._cfg.check_hz
        dues = [d for d in (t.stale_due() for t in self.twins.values()) if d is not None]
        if not dues:
            return max(period, self._cfg.stale_after_s)  # a frame arriving meanwhile is due later than that
        return max(period, min(dues) - time.monotonic())

    def check(self) -> None:
        if self._session is None:
            return
        for twin in self.twins.values():
            stale = twin.check()
            if stale is not None:
                pose, event = stale
                self._publish(pose)
                self._emit([event])

    def close(self) -> None:
        self._bg.close()
        for twin in self.twins.values():
            twin.close()
        log.info("twin stopped, recordings closed")

    def _declare(self, session: zenoh.Session) -> None:
        self._session = session
        for i in self.twins:
            self._publishers[i] = Publishers(
                msgpack_publisher(session, keys.twin_pose(i)), msgpack_publisher(session, keys.events(i))
            )
        # In arrival order: a drone's commands and events set the flight phase that gates its estimator,
        # so the same stream must reach it in the same order for the same estimate, live or replayed
        # (with a thread per subscriber, a loaded run replayed a recording 1.5 mm off its live poses).
        if len(self.twins) > PER_ID_LIMIT:
            # One subscription for the three, so one channel keeps their order; it brings the camera
            # frames too (tello/<id>/video), dropped unread.
            self._intake = BatchIntake(session, keys.streams(keys.ANY), self._on_stream, SERVICE)
        else:
            self._listen(keys.state, self._on_state)
            self._listen(keys.cmd, self._on_cmd)
            self._listen(keys.events, self._on_event)
        self._listen(keys.twin_record, self._on_record)
        self._answer(keys.twin_pose, lambda q, t: reply_msg(q, keys.twin_pose(t.id), t.pose()))
        self._answer(keys.twin_state, lambda q, t: reply_msg(q, keys.twin_state(t.id), t.state()))
        self._answer(keys.twin_trajectory, self._reply_trajectory)
        for i in self.twins:  # last: a token means this twin listens and answers
            self._declared.append(session.liveliness().declare_token(keys.alive(i, SERVICE)))
        log.info("twin serving %d drone(s): %s", len(self.twins), " ".join(list(self.twins)[:20]))

    def _undeclare(self, session: zenoh.Session) -> None:
        self._session = None
        for d in reversed(self._declared):
            d.undeclare()
        self._declared.clear()
        if self._intake is not None:
            self._intake.close()  # its last batch goes out on the still open session
            self._intake = None
        for p in self._publishers.values():
            p.pose.undeclare()
            p.events.undeclare()
        self._publishers.clear()

    # ---- declarations -----------------------------------------------------

    def _listen(self, key_of: Callable[[str], str], handler: Callable[[DroneTwin, bytes], None]) -> None:
        assert self._session is not None

        def on_sample(sample: zenoh.Sample) -> None:
            twin = self.twins.get(keys.served_id(str(sample.key_expr)))
            if twin is not None:
                handler(twin, sample.payload.to_bytes())

        def on_sample_of(twin: DroneTwin) -> Callable[[zenoh.Sample], None]:
            return lambda sample: handler(twin, sample.payload.to_bytes())  # the key is this twin's own

        name = key_of(keys.ANY)
        if len(self.twins) > PER_ID_LIMIT:
            self._declared.append(
                self._session.declare_subscriber(name, in_arrival_order(guarded(name, on_sample)))
            )
            return
        for i, twin in self.twins.items():
            self._declared.append(
                self._session.declare_subscriber(
                    key_of(i), in_arrival_order(guarded(name, on_sample_of(twin)))
                )
            )

    def _answer(
        self, key_of: Callable[[str], str], handler: Callable[[zenoh.Query, DroneTwin], None]
    ) -> None:
        assert self._session is not None

        def on_query(ids: list[str]) -> Callable[[zenoh.Query], None]:
            def answer(query: zenoh.Query) -> None:
                asked = zenoh.KeyExpr(str(query.key_expr))
                for i in ids:
                    if asked.intersects(zenoh.KeyExpr(key_of(i))):
                        handler(query, self.twins[i])

            return answer

        name = key_of(keys.ANY)
        if len(self.twins) > PER_ID_LIMIT:
            self._declared.append(
                self._session.declare_queryable(name, guarded(name, on_query(list(self.twins))))
            )
            return
        for i in self.twins:
            self._declared.append(self._session.declare_queryable(key_of(i), guarded(name, on_query([i]))))

    # ---- handlers -----------------------------------------------------------

    def _on_stream(self, key: str, sample: zenoh.Sample) -> None:
        """A fleet's sample of tello/<id>/state, /cmd, /events or /video, by its key's last chunk."""
        _, drone_id, kind = key.split("/", 2)
        twin = self.twins.get(drone_id)
        handler = self._stream_handlers.get(kind)
        if twin is not None and handler is not None:
            handler(twin, sample.payload.to_bytes())

    def _on_state(self, twin: DroneTwin, payload: bytes) -> None:
        try:
            frame = StateFrame.model_validate(msgpack.unpackb(payload, raw=False))
        except (ValueError, ValidationError, msgpack.UnpackException, TypeError) as exc:
            log.warning("drone %s: undecodable state frame dropped: %s", twin.id, exc)
            return
        pose, events = twin.on_frame(frame)
        self._publish(pose)
        if events:
            self._emit(events)

    def _on_cmd(self, twin: DroneTwin, payload: bytes) -> None:
        self._emit(twin.on_command(codec.decode_command(payload)))

    def _on_event(self, twin: DroneTwin, payload: bytes) -> None:
        try:
            event = codec.decode(payload, Event)
        except codec.DecodeError:
            return  # not ours to police; the publisher's problem
        self._emit(twin.on_event(event))

    def _on_record(self, twin: DroneTwin, payload: bytes) -> None:
        self._emit(twin.on_record(payload.decode("utf-8", errors="replace")))

    def _reply_trajectory(self, query: zenoh.Query, twin: DroneTwin) -> None:
        raw = query_param(query, "last")
        last = None
        if raw is not None:
            try:
                last = int(raw)
            except ValueError:
                query.reply_err(f"last must be an integer, got {raw[:16]!r}".encode())
                return
        reply_msg(query, keys.twin_trajectory(twin.id), twin.trajectory(last))

    def _publish(self, pose: Pose) -> None:
        pubs = self._publishers.get(pose.id)
        if pubs is not None:
            self._put(pubs.pose, codec.to_msgpack(pose))

    def _put(self, pub: zenoh.Publisher, payload: bytes) -> None:
        """On the calling thread; a fleet's, at the end of the intake's batch (which keeps their order)."""
        intake = self._intake
        if intake is not None:
            intake.put(pub, payload)
        else:
            put_quietly(pub, payload)

    def _emit(self, events: list[Event]) -> None:
        for e in events:
            if e.type == "stale":
                log.warning("drone %s: stale: %s", e.id, e.reason)
            elif e.type == "fresh":
                log.info("drone %s: fresh again", e.id)
            elif e.type == "info":
                log.warning("drone %s: %s", e.id, e.reason)
            pubs = self._publishers.get(e.id)
            if pubs is not None:
                self._put(pubs.events, codec.to_msgpack(e))
