"""One drone's twin: estimator, flight-state classifier, freshness and recorder behind one lock.

No Zenoh here: the node hands in decoded messages and publishes what comes
back. Clocks are injected (wall time for stamps, monotonic for freshness).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from common.codec import Rejection
from common.models import Command, Event, FlightState, Pose, StateFrame
from common.pads import PadLayout
from services.twin.config import TwinConfig
from services.twin.estimator import Estimate, PoseEstimator
from services.twin.flight_state import FlightStateClassifier, Motion
from services.twin.freshness import Change, Freshness
from services.twin.models import FreshnessInfo, TrajectoryReply, TwinState
from services.twin.recording import CommandLogRow, Recorder, TrajectoryRow

if TYPE_CHECKING:  # shapely loads only in a process given a map
    from common.worldmap import WorldMap

# Outcomes worth a line in the command log; the twin's own events (stale, fresh, recording) are not.
LOGGED_EVENTS = frozenset({"accepted", "rejected", "sent", "answered", "retried", "failed", "failsafe"})


class DroneTwin:
    def __init__(
        self,
        drone_id: str,
        cfg: TwinConfig,
        recorder: Recorder | None = None,
        wall: Callable[[], float] = time.time,
        mono: Callable[[], float] = time.monotonic,
        pads: PadLayout | None = None,
        worldmap: WorldMap | None = None,
    ):
        self.id = drone_id
        start = None if worldmap is None else worldmap.start(drone_id)
        if start is not None:  # the map's start point of this drone beats the fleet-wide one
            cfg = cfg.model_copy(update={"x": start[0], "y": start[1]})
        self._map = worldmap
        self._cfg = cfg
        self._recorder = recorder
        self._wall = wall
        self._mono = mono
        self._lock = threading.Lock()
        self._estimator = PoseEstimator(cfg, pads)
        self._classifier = FlightStateClassifier(cfg)
        self._freshness = Freshness(cfg.stale_after_s)
        self._frames = 0
        self._last_frame: StateFrame | None = None
        self._last_cmd: str | None = None
        self._speed_cm_s = float(cfg.speed_cm_s)
        self._pose = Pose(
            id=drone_id,
            t=wall(),
            x=cfg.x,
            y=cfg.y,
            z=cfg.z,
            yaw=cfg.yaw,
            vx=0.0,
            vy=0.0,
            vz=0.0,
            flight_state=FlightState.UNKNOWN,
            stale=True,
        )

    # ---- inputs -----------------------------------------------------------

    def on_frame(self, frame: StateFrame) -> tuple[Pose, list[Event]]:
        """One state frame: the new pose, and any events it causes (fresh, recording)."""
        with self._lock:
            events: list[Event] = []
            if self._freshness.on_frame(self._mono()) is Change.FRESH:
                events.append(self._event("fresh", reason="state frames are back"))
            self._frames += 1
            self._last_frame = frame
            airborne = self._classifier.airborne
            est = self._estimator.update(frame, airborne)
            state = self._classifier.update(
                Motion(
                    t=est.t,
                    v_forward=est.v_forward,
                    v_left=est.v_left,
                    vz=est.vz_reading,
                    yaw_rate=est.yaw_rate,
                    height=est.height,
                )
            )
            pose = self._pose = self._pose_of(est, state, frame)
            # The frame that ends a flight belongs to it, and so does the one that starts it.
            rec = self._recorder
            recording = rec is not None and rec.active
            if rec is not None and recording:
                rec.point(_row(pose))
            events += self._follow_phase(airborne)
            if not recording and rec is not None and rec.active:
                rec.point(_row(pose))
            return self._pose, events

    def on_command(self, command: Command | Rejection) -> list[Event]:
        """A command seen on tello/<id>/cmd (or one that could not be decoded)."""
        with self._lock:
            airborne = self._classifier.airborne
            if isinstance(command, Command):
                text = command.sdk_text()
                self._last_cmd = text
                self._classifier.command(command.cmd, self._wall())
                events = self._follow_phase(airborne)
                self._log(
                    CommandLogRow(
                        t=self._wall(),
                        event="cmd",
                        cmd=text,
                        token=_token(command.token),
                        source=command.source,
                    )
                )
                return events
            self._log(
                CommandLogRow(
                    t=self._wall(),
                    event="cmd",
                    reason=command.reason,
                    token=_token(command.token),
                    source=command.source,
                )
            )
            return []

    def on_event(self, event: Event) -> list[Event]:
        """An event on tello/<id>/events: command outcomes feed the log and the classifier."""
        if event.type not in LOGGED_EVENTS:
            return []
        with self._lock:
            airborne = self._classifier.airborne
            name = (event.cmd or "").split(" ", 1)[0]
            if event.type == "sent":
                self._classifier.command(name, self._wall())
            elif event.type in ("answered", "rejected", "failed"):
                self._classifier.outcome(name, event.type, event.reply)
            if event.type == "answered":
                self._speed_cm_s = _answered_speed(event) or self._speed_cm_s
            events = self._follow_phase(airborne)
            self._log(
                CommandLogRow(
                    t=self._wall(),
                    event=event.type,
                    cmd=event.cmd,
                    token=_token(event.token),
                    source=event.source,
                    reply=event.reply,
                    reason=event.reason or event.action,
                    rtt_ms=event.rtt_ms,
                )
            )
            return events

    def on_record(self, text: str) -> list[Event]:
        """An explicit `start` or `stop` on tello/<id>/twin/record."""
        word = text.strip().lower()
        with self._lock:
            if self._recorder is None or word not in ("start", "stop"):
                return [self._event("info", reason=f"twin/record: expected start or stop, got {text[:32]!r}")]
            if word == "start":
                started = self._recorder.start(manual=True)
                if started is None:
                    return [
                        self._event(
                            "info", reason="twin/record: cannot write the recording (see the twin's log)"
                        )
                    ]
                return [self._event("recording", action="start", reason=str(started))]
            stopped = self._recorder.stop()
            return [] if stopped is None else [self._event("recording", action="stop", reason=str(stopped))]

    def stale_due(self) -> float | None:
        """The monotonic time at which `check` would find this twin stale; None when it cannot."""
        with self._lock:
            return self._freshness.due()

    def check(self) -> tuple[Pose, Event] | None:
        """The periodic freshness check: the stale pose and the event when the twin just went stale."""
        with self._lock:
            now = self._mono()
            if self._freshness.check(now) is not Change.STALE:
                return None
            state = self._classifier.mark_stale()
            self._pose = self._pose.model_copy(update={"stale": True, "flight_state": state})
            age = self._freshness.age(now) or 0.0
            return self._pose, self._event("stale", reason=f"no state frame for {age:.2f} s")

    # ---- answers ------------------------------------------------------------

    def pose(self) -> Pose:
        with self._lock:
            return self._pose

    def state(self) -> TwinState:
        with self._lock:
            est = self._estimator.last
            frame = self._last_frame
            fresh = self._freshness
            return TwinState(
                id=self.id,
                t=self._wall(),
                pose=self._pose,
                flight_state=self._pose.flight_state,
                phase=self._classifier.phase.value,
                stale=self._pose.stale,
                freshness=FreshnessInfo(
                    stale=fresh.stale,
                    age_s=fresh.age(self._mono()),
                    stale_after_s=fresh.stale_after_s,
                    times_stale=fresh.times_stale,
                    frames=self._frames,
                ),
                battery=None if frame is None else frame.bat,
                templ=None if frame is None else frame.templ,
                temph=None if frame is None else frame.temph,
                height_sigma=0.0 if est is None else est.sigma_z,
                baro_bias=0.0 if est is None else est.baro_bias,
                distance_m=0.0 if est is None else est.distance,
                speed_cm_s=self._speed_cm_s,
                recording=None
                if self._recorder is None or not self._recorder.active
                else str(self._recorder.file),
                last_cmd=self._last_cmd,
                last_frame=frame,
            )

    def trajectory(self, last: int | None = None) -> TrajectoryReply:
        with self._lock:
            rec = self._recorder
            points = [] if rec is None else list(rec.points)
            if last is not None:
                points = points[-last:] if last > 0 else []
            return TrajectoryReply(
                id=self.id,
                t=self._wall(),
                file=None if rec is None or rec.file is None else str(rec.file),
                active=rec is not None and rec.active,
                points=points,
            )

    def close(self) -> None:
        with self._lock:
            if self._recorder is not None:
                self._recorder.stop()

    # ---- inside -------------------------------------------------------------

    def _follow_phase(self, was_airborne: bool) -> list[Event]:
        """Open a recording at take-off and close it on the ground (explicit recordings run on)."""
        state = self._classifier.state
        if not self._pose.stale and state is not self._pose.flight_state:
            self._pose = self._pose.model_copy(
                update={"flight_state": state}
            )  # a command's effect shows at once
        rec = self._recorder
        airborne = self._classifier.airborne
        if rec is None or airborne == was_airborne:
            return []
        if airborne and not rec.active:
            started = rec.start()
            return [] if started is None else [self._event("recording", action="start", reason=str(started))]
        if not airborne and rec.active and not rec.manual:
            stopped = rec.stop()
            return [self._event("recording", action="stop", reason=str(stopped))]
        return []

    def _pose_of(self, est: Estimate, state: FlightState, frame: StateFrame) -> Pose:
        fence = obstacle = near = None
        if self._map is not None:
            where = self._map.whereabouts((est.x, est.y, est.z))
            fence, obstacle, near = round(where.fence, 3), where.obstacle, where.obstacle_id
            obstacle = None if obstacle is None else round(obstacle, 3)
        return Pose(
            id=self.id,
            t=est.t,
            x=est.x,
            y=est.y,
            z=est.z,
            yaw=est.yaw,
            vx=est.vx,
            vy=est.vy,
            vz=est.vz,
            flight_state=state,
            stale=False,
            uncertainty=est.sigma_xy,
            battery=frame.bat,
            seq=frame.seq,
            fix_age_s=None if est.fix_t is None else max(0.0, est.t - est.fix_t),
            fence_distance=fence,
            obstacle_distance=obstacle,
            obstacle=near,
        )

    def _log(self, row: CommandLogRow) -> None:
        if self._recorder is not None:
            self._recorder.command(row)

    def _event(self, kind: str, **fields: object) -> Event:
        return Event.model_validate(
            {"type": kind, "id": self.id, "t": self._wall(), "source": "twin", **fields}
        )


def _row(pose: Pose) -> TrajectoryRow:
    """The trajectory row of a frame's pose: its time, kinematics, flight state and battery."""
    return TrajectoryRow.model_validate(pose, from_attributes=True)


def _answered_speed(event: Event) -> float | None:
    """The flight speed an answered `speed x` set or a `speed?` read, in cm/s; None for other answers."""
    words = (event.cmd or "").split()
    reply = (event.reply or "").strip().lower()
    try:
        if words[:1] == ["speed"] and len(words) == 2 and reply == "ok":
            return float(words[1])
        if words == ["speed?"]:
            value = float(reply)
            return value if math.isfinite(value) and value > 0.0 else None
    except ValueError:
        return None
    return None


def _token(token: str | int | None) -> str | None:
    return None if token is None else str(token)
