"""The fleet mission core: one mission at a time over the served drones. Pure: no Zenoh, clock injected.

Theory of operation
-------------------
The node hands in decoded twin poses, driver events, control requests and
clock ticks; every call returns the Effects to publish (commands per drone,
whether the status changed). The rules:

Start (`run`)
- while a mission runs, another `run` is ignored (logged): the running one
  goes on, its status unchanged;
- refused (status `refused`, with the reason) when the mission names a drone
  this service does not serve, or when a drone's twin pose is stale, or its
  newest fresh one older than `pose_max_age_s`, or it is not on the ground;
- otherwise step 0 begins: every drone is sent `takeoff` in the same call.

Steps
- step k begins only when every drone has finished step k-1: its commands
  answered `ok` one after another, its hover's seconds over; a drone with
  nothing to do in a step has finished it at once;
- a step with a scheduled time (`at`, s after the takeoff was sent) begins at
  that time, not before; a drone that has not finished step k-1 by then stops
  the mission (the schedule is part of the plan);
- a formation step turns each drone's target into `go` legs from its twin
  pose when the step begins;
- after the last step every drone is sent `land`; all answered: `done`.

Stop
- any of these, for a drone of the running mission, stops it: an answer other
  than `ok`, a `failed` or `rejected` command (the driver or its guard refused
  it), no outcome within `outcome_timeout_s`, a `link` event `lost`, a
  `failsafe` or `guard` event that hovers or lands the drone, no fresh twin
  pose for `pose_max_age_s` (a stale spell shorter than that, as a loaded
  machine makes now and then, passes; a lost link is the driver's to see
  first); so does `abort` from any client;
- then every drone of the mission is sent `stop` (hover) in the same call,
  once, the status is `aborted` with the reason, and nothing more is sent.
  Outcomes arriving later are ignored. The driver's own fail-safes (a lost
  link lands the drone) go on as they do for any pilot.

Commands carry `source: "mission"` and the token `mission-<run>-<step>-<id>-<n>` (n counts every
command the service sent).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from common.models import Command, Event, FlightState, MissionState, MissionStatus, Pose
from services.mission.config import MissionConfig
from services.mission.control import Control
from services.mission.plan import LAND_STEP, SOURCE, GoTo, Hover, PlanStep, Send, go_legs, plan_of

log = logging.getLogger(__name__)

GROUND_HEIGHT_M = 0.2  # with an Unknown flight state, lower than this counts as on the ground
HOVER = Command(cmd="stop", source=SOURCE)


@dataclass
class Effects:
    """What one input made the mission do: commands to send per drone, a status change."""

    commands: list[tuple[str, Command]] = field(default_factory=list)
    status_changed: bool = False


@dataclass
class _Drone:
    """One drone's part of the current step."""

    queue: list[Command] = field(default_factory=list)
    token: str | None = None  # of the command awaiting its outcome
    sent_at: float = 0.0
    hover_until: float | None = None

    @property
    def finished(self) -> bool:
        return self.token is None and not self.queue and self.hover_until is None


def on_ground(pose: Pose) -> bool:
    if pose.flight_state is FlightState.STANDBY:
        return True
    return pose.flight_state is FlightState.UNKNOWN and pose.z <= GROUND_HEIGHT_M


class FleetMission:
    def __init__(self, ids: list[str], cfg: MissionConfig, clock: Callable[[], float] = time.time):
        self.ids = list(ids)
        self.cfg = cfg
        self._clock = clock
        self._lock = threading.RLock()
        self._poses: dict[str, Pose] = {}
        self._fresh_at: dict[str, float] = {}  # t of each drone's newest pose that was not stale
        self._plan: list[PlanStep] = []
        self._drones: dict[str, _Drone] = {}
        self._run = 0
        self._sent = 0  # commands sent by this service, for unique tokens
        self._step = 0
        self._state: MissionState = "idle"
        self._name: str | None = None
        self._started: float | None = None
        self._reason: str | None = None

    # ---- inputs -----------------------------------------------------------

    def on_pose(self, pose: Pose) -> None:
        with self._lock:
            self._poses[pose.id] = pose
            if not pose.stale:
                self._fresh_at[pose.id] = pose.t

    def on_control(self, control: Control) -> Effects:
        with self._lock:
            if control.action == "abort":
                if self._state != "running":
                    return Effects()
                return self._stop(f"aborted by a client at {self._step_name()}")
            assert control.mission is not None
            if self._state == "running":
                # The running mission goes on; the refusal is the requester's to see in the log.
                log.warning("mission %s refused: mission %s is running", control.mission.name, self._name)
                return Effects()
            return self._start(control)

    def on_bad_control(self, reason: str) -> Effects:
        """A control message that means nothing: a mission that did not start is `refused` with why."""
        with self._lock:
            if self._state == "running":
                return Effects()
            self._plan, self._drones = [], {}
            self._set("refused", None, reason)
            return Effects(status_changed=True)

    def on_event(self, drone: str, event: Event) -> Effects:
        with self._lock:
            if self._state != "running" or drone not in self._drones:
                return Effects()
            d = self._drones[drone]
            if event.token is not None and event.token == d.token:
                return self._outcome(drone, d, event)
            problem = _alarm(event)
            if problem is not None:
                return self._stop(f"{self._step_name()}: drone {drone}: {problem}")
            return Effects()

    def tick(self) -> Effects:
        with self._lock:
            if self._state != "running":
                return Effects()
            now = self._clock()
            for drone, d in self._drones.items():
                if d.token is not None and now - d.sent_at > self.cfg.outcome_timeout_s:
                    return self._stop(
                        f"{self._step_name()}: drone {drone}: no outcome within {self.cfg.outcome_timeout_s:g} s"
                    )
                stale = self._stale(drone, now)
                if stale is not None:
                    return self._stop(f"{self._step_name()}: drone {drone}: {stale}")
                if d.hover_until is not None and now >= d.hover_until:
                    d.hover_until = None
            return self._advance(now)

    # ---- answers ------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._state == "running"

    @property
    def flying_ids(self) -> list[str]:
        """The drones of the running mission (none when it is not running)."""
        with self._lock:
            return list(self._drones) if self._state == "running" else []

    def status(self) -> MissionStatus:
        with self._lock:
            known = bool(self._plan)
            return MissionStatus(
                t=self._clock(),
                state=self._state,
                name=self._name,
                run=self._run,
                drones=tuple(self._drones),
                step=self._step if known else None,
                steps=len(self._plan) - 2 if known else None,
                step_name=self._step_name() if known else None,
                started=self._started,
                reason=self._reason,
            )

    # ---- internals ------------------------------------------------------------

    def _start(self, control: Control) -> Effects:
        assert control.mission is not None
        mission = control.mission
        now = self._clock()
        problem = self._cannot_start(mission.ids, now)
        if problem is not None:
            log.warning("mission %s refused: %s", mission.name, problem)
            self._plan, self._drones = [], {}
            self._set("refused", mission.name, problem)
            return Effects(status_changed=True)
        self._run += 1
        self._plan = plan_of(mission)
        self._drones = {i: _Drone() for i in mission.ids}
        self._started = now
        self._set("running", mission.name, None)
        log.info(
            "mission %s (run %d) starts: drones %s, %d steps",
            mission.name,
            self._run,
            ", ".join(mission.ids),
            len(self._plan) - 2,
        )
        return self._begin(0, now)

    def _cannot_start(self, ids: list[str], now: float) -> str | None:
        unknown = [i for i in ids if i not in self.ids]
        if unknown:
            return f"drone(s) {', '.join(unknown)} not served by this mission service (serving {', '.join(self.ids)})"
        for i in ids:
            stale = self._stale(i, now)
            if stale is None and self._poses[i].stale:
                stale = "the twin's pose is stale: no state from the drone"
            if stale is not None:
                return f"drone {i}: {stale}"
            if not on_ground(self._poses[i]):
                return f"drone {i} is not on the ground: every drone takes off together"
        return None

    def _stale(self, drone: str, now: float) -> str | None:
        """Why the drone's twin pose cannot be trusted, or None: no fresh pose for `pose_max_age_s`."""
        pose = self._poses.get(drone)
        if pose is None:
            return "no twin pose: is the twin running?"
        age = now - self._fresh_at.get(drone, -math.inf)
        if age <= self.cfg.pose_max_age_s:
            return None
        if pose.stale:
            return f"the twin's pose has been stale for over {self.cfg.pose_max_age_s:g} s: no state from the drone (link lost?)"
        return f"no fresh twin pose for {age:.1f} s (is the twin running?)"

    def _begin(self, k: int, now: float) -> Effects:
        self._step = k
        step = self._plan[k]
        out = Effects(status_changed=True)
        for drone, d in self._drones.items():
            action = step.actions.get(drone)
            d.queue, d.token, d.hover_until = [], None, None
            if isinstance(action, Send):
                d.queue = list(action.commands)
            elif isinstance(action, Hover):
                d.hover_until = now + action.seconds
            elif isinstance(action, GoTo):
                p = self._poses[drone]
                d.queue = go_legs(p.x, p.y, p.z, p.yaw, action.target, action.speed)
        log.info("mission %s: %s begins", self._name, step.name)
        for drone, d in self._drones.items():
            self._send_next(drone, d, now, out)
        return out

    def _send_next(self, drone: str, d: _Drone, now: float, out: Effects) -> None:
        if not d.queue:
            return
        command = d.queue.pop(0)
        self._sent += 1
        d.token = f"mission-{self._run}-{self._step}-{drone}-{self._sent}"
        d.sent_at = now
        out.commands.append((drone, command.model_copy(update={"token": d.token})))

    def _outcome(self, drone: str, d: _Drone, event: Event) -> Effects:
        where = f"{self._step_name()}: drone {drone}"
        if event.type in ("accepted", "sent", "retried"):
            return Effects()
        if event.type == "answered" and (event.reply or "").strip().lower() == "ok":
            d.token = None
            out = Effects()
            self._send_next(drone, d, self._clock(), out)
            return self._merge(out, self._advance(self._clock()))
        if event.type == "answered":
            return self._stop(f"{where}: {event.cmd} answered {event.reply!r}")
        if event.type == "rejected":
            return self._stop(f"{where}: {event.cmd} refused: {event.reason}")
        if event.type == "failed":
            return self._stop(f"{where}: {event.cmd} failed: {event.reason}")
        return Effects()

    def _advance(self, now: float) -> Effects:
        if self._state != "running":
            return Effects()
        done = all(d.finished for d in self._drones.values())
        last = len(self._plan) - 1
        if done and self._step == last:
            self._set("done", self._name, None)
            log.info("mission %s (run %d) done", self._name, self._run)
            return Effects(status_changed=True)
        if self._step == last:
            return Effects()
        nxt = self._plan[self._step + 1]
        due = None if nxt.at is None or self._started is None else self._started + nxt.at
        if due is not None and now >= due and not done:
            late = ", ".join(i for i, d in self._drones.items() if not d.finished)
            return self._stop(
                f"{self._step_name()}: drone(s) {late} not finished at {nxt.name}'s scheduled start ({nxt.at:g} s)"
            )
        if done and (due is None or now >= due):
            return self._begin(self._step + 1, now)
        return Effects()

    def _stop(self, reason: str) -> Effects:
        if self._step_name() == LAND_STEP and self._state == "running":
            # A stop would supersede the landings under way: whoever is landing keeps landing (the
            # driver lands again after an error answer to land, and lands a drone whose link is lost).
            log.warning(
                "mission %s (run %d) stopped in its landing, the fleet lands: %s",
                self._name,
                self._run,
                reason,
            )
            out = Effects(status_changed=True)
        else:
            log.warning("mission %s (run %d) stopped, the fleet hovers: %s", self._name, self._run, reason)
            out = Effects(commands=[(i, HOVER) for i in self._drones], status_changed=True)
        for d in self._drones.values():
            d.queue, d.token, d.hover_until = [], None, None
        self._set("aborted", self._name, reason)
        return out

    def _set(self, state: MissionState, name: str | None, reason: str | None) -> None:
        self._state, self._name, self._reason = state, name, reason

    def _step_name(self) -> str:
        return self._plan[self._step].name if self._plan else ""

    @staticmethod
    def _merge(a: Effects, b: Effects) -> Effects:
        return Effects(a.commands + b.commands, a.status_changed or b.status_changed)


def _alarm(event: Event) -> str | None:
    """What an event that is no command's outcome says went wrong with the drone, or None."""
    if event.type == "link" and event.state == "lost":
        return f"link lost ({event.reason})"
    if event.type in ("failsafe", "guard") and event.action in ("hover", "land"):
        return f"{event.type} {event.action}: {event.reason}"
    return None
