"""The guard: commands checked against the map (docs/map.md) and the other drones' twin poses.

Pure: the edge hands in twin poses and commands with the monotonic `now`,
and executes what comes back through the drone's safety core. Rules:

- `forward`/`back`/`left`/`right`/`up`/`down`, `go`, `curve`, `jump`,
  `flip` and `takeoff` are refused (a `rejected` event with the reason) when
  their path, from the twin's pose, leaves the fence or passes within
  `margin_m` of an obstacle, or passes within `separation_m` of another
  drone (where it is, and where its last accepted move takes it);
- a command flown in a mission pad's frame (`go`/`curve` with a pad, `jump`)
  is checked for every heading the pad may lie at (the map places a pad, not
  its rocket), from each pad of the map with that number (any pad for `m-1`,
  the first seen, and `m-2`, the nearest); a pad the map does not hold is
  refused, since nothing says where the command flies;
- `rc` that would carry the drone into the fence or an obstacle within
  `lookahead_s`, or closer than `separation_m` to a drone it converges on,
  is answered with a hover (`rc 0 0 0 0`, a `guard` event), and the rc itself
  ends `rejected` with the reason, so its caller hears of it;
- on every check (`check_s`): a flying drone under `rc` is held the same
  way (and, under `stale_policy` `refuse`, when its pose has gone stale), and a drone found outside the fence (its sides or ceiling; below the
  floor is the ground) hovers (`stop`), then lands after `outside_hover_s`
  (PX4's geofence action);
- without a fresh twin pose (none, stale, or older than `pose_max_age_s`)
  a command that moves the drone follows `stale_policy`: `refuse` it (an
  `rc` is answered with a hover instead, since a refused one would leave
  the last stick in force), or `warn` (pass it, with a `guard` event).
  Never a silent pass.

A pose's age is counted from its own time (the twin's `t`, Unix s), not from
its arrival here: a pose that comes late is as old as the estimate in it.
That compares the twin's clock with this process's wall clock, so the two
must agree (one machine, or NTP-synced hosts); a twin clock ahead of ours
makes poses look younger than they are (the age is never below zero).

Commands the driver accepted but the pose does not show yet (a turn or a
move still flying, or the pose lagging behind its end) are the drone's
intent: a move is checked from the pose *and* from every place that intent
may end at (the end of the accepted moves, one per pad and heading after a
pad-frame command; the heading after the accepted turns), and passes only if
every path is clear. Other drones see every such end as where it may be. The intent ends when a
pose shows it, or when a pose is newer than the time the intent needs.

Another drone counts where its pose puts it, grown by how far it can have
flown since (`max_speed_mps` x (its pose's age + `pose_lag_s`)): a stale
neighbour is not skipped, it is a wider one (forgotten after
`plan_memory_s`). Only a neighbour known to stand on the ground is skipped:
Standby, or Unknown (a stale pose's state) at its last height within
`ground_m` of the floor.

Commands that do not move the drone (`land`, `stop`, `emergency`, reads,
`speed`, turns) always pass: the guard never stands between a pilot and
a landing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from common import codec, paths, sdk
from common.models import Command, Event, FlightState, Pose
from common.timeouts import DEFAULT_TIMES
from services.driver.jobs import Events
from services.driver.safety import Action, DroneSafety

if TYPE_CHECKING:  # shapely loads only in a process given a map
    from common.worldmap import Pad, Vec3, WorldMap

SOURCE = "guard"
HOVER = Command(cmd="rc", args=(0, 0, 0, 0), source=SOURCE)
STOP = Command(cmd="stop", source=SOURCE)
LAND = Command(cmd="land", source=SOURCE)

_BODY = {
    "forward": (1.0, 0.0, 0.0),
    "back": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0),
    "up": (0.0, 0.0, 1.0),
    "down": (0.0, 0.0, -1.0),
}
PAD_HEADINGS = 16  # headings a pad is tried at when the map does not say where its rocket points
MAX_ENDS = 48  # places a drone may be in after its accepted moves; beyond, wait for its pose
FLIP_REACH_M = 0.5  # how far a flip carries the drone, up and to its side (more than the Tello's)
_FLIP = {"l": (0.0, 1.0), "r": (0.0, -1.0), "f": (1.0, 0.0), "b": (-1.0, 0.0)}
# An intent (commands accepted, not yet in the pose) lasts as long as the slowest drone needs to fly it
# (moves at 0.3 m/s, turns at 30 deg/s: below the Tello's and the sim's rates) and a settling time, unless a
# pose shows it first (within these tolerances).
_INTENT_SPEED_MPS = 0.3
_INTENT_TURN_DPS = 30.0
_INTENT_SETTLE_S = 1.0
_INTENT_REACHED_M = 0.2
_INTENT_TURNED_DEG = 5.0


@dataclass(frozen=True)
class GuardParams:
    margin_m: float = 0.3  # keep this far from obstacles and inside the fence's sides and ceiling
    separation_m: float = 1.0  # least distance between two drones
    lookahead_s: float = 1.0  # rc: how far ahead its velocity is followed
    pose_max_age_s: float = 0.5  # an older twin pose counts as missing
    stale_policy: Literal["refuse", "warn"] = "refuse"
    rc_speed_mps: float = 1.0  # horizontal speed at full stick (the sim's rc_speed)
    rc_vertical_mps: float = 0.8
    takeoff_height_m: float = 0.8
    outside_hover_s: float = 2.0  # outside the fence: hover this long, then land
    check_s: float = 0.1  # interval of the rc and fence checks
    plan_memory_s: float = 30.0  # another drone's accepted move counts this long
    max_speed_mps: float = 1.0  # the fastest a drone flies (SDK moves top out at 100 cm/s, as full-stick rc)
    pose_lag_s: float = 0.2  # the poses' lag behind the drone even when fresh: separation grows by its travel
    ground_m: float = 0.3  # a neighbour of unknown state this close to the floor stands on it
    # A pad the drone flies by lies this close to it: twice the driver's pad_reach (common.timeouts).
    pad_reach_m: float = 2.0 * DEFAULT_TIMES.pad_reach_cm / 100.0


@dataclass(frozen=True)
class Verdict:
    """What to do with one command: submit `command` (the original or a hover), or refuse it."""

    command: Command | None
    refusal: str | None = None  # why it is refused, or replaced by a hover
    events: tuple[Event, ...] = ()


@dataclass
class _Seen:
    pose: Pose
    at: float  # monotonic time it arrived
    rc: Vec3 | None = None  # world velocity commanded by the last non-zero rc, m/s
    plans: tuple[Vec3, ...] = ()  # where the last accepted move may end (several in a pad's frame)
    plan_at: float = 0.0
    outside_since: float | None = None
    landing: bool = False
    intent: tuple[Vec3, ...] = ()  # where the accepted moves may end, until a pose shows it
    intent_yaw: float | None = None  # the heading after the accepted turns, until a pose shows it
    intent_until: float = 0.0  # Unix s: a pose newer than this shows the intent, whatever it says


@dataclass
class Guard:
    worldmap: WorldMap
    params: GuardParams = GuardParams()
    seen: dict[str, _Seen] = field(default_factory=dict)
    next_check: float = 0.0
    clock: Callable[[], float] = time.time  # the wall clock of its events (injected in tests)

    # ---- inputs ------------------------------------------------------------

    def on_pose(self, pose: Pose, now: float) -> None:
        at = now - self._age(pose)  # on `now`'s clock, when the twin estimated it
        old = self.seen.get(pose.id)
        if old is None:
            self.seen[pose.id] = _Seen(pose, at)
            return
        old.pose, old.at = pose, at
        if pose.t >= old.intent_until:
            old.intent, old.intent_yaw = (), None
            return
        # One end reached: it is there. Near one of a pad command's many ends says nothing: only time does.
        if len(old.intent) == 1 and _dist(_xyz(pose), old.intent[0]) < _INTENT_REACHED_M:
            old.intent = ()
        if old.intent_yaw is not None and _angle(pose.yaw, old.intent_yaw) < _INTENT_TURNED_DEG:
            old.intent_yaw = None

    def on_pose_payload(self, payload: bytes, now: float) -> None:
        try:
            self.on_pose(codec.decode(payload, Pose), now)
        except codec.DecodeError:
            return  # not a pose: the twin's problem, and the drone counts as without one

    def check(self, drone_id: str, command: Command, now: float) -> Verdict:
        """The guard's verdict on one command for `drone_id`."""
        name = command.cmd
        if name in ("cw", "ccw"):
            self._turned(drone_id, int(command.args[0]) * (-1 if name == "cw" else 1))
            return Verdict(command)
        if name not in _BODY and name not in ("go", "curve", "jump", "flip", "takeoff", "rc"):
            return Verdict(command)
        if name == "rc" and all(int(v) == 0 for v in command.args):
            self._rc(drone_id, None)
            return Verdict(command)
        seen = self._fresh(drone_id, now)
        text = command.sdk_text()
        if seen is None:
            why = f"no fresh twin pose of drone {drone_id}"
            if self.params.stale_policy == "refuse" and name == "rc":
                # Refused, an rc would leave the drone's last stick in force, flown blind (bench/guard.py
                # saw drones fly on into each other that way): hold it instead.
                self._rc(drone_id, None)
                reason = f"rc: {why} (stale_policy refuse)"
                event = self._event(drone_id, cmd=text, action="hover", reason=reason)
                return Verdict(HOVER, f"guard: {reason}: held with a hover", (event,))
            if self.params.stale_policy == "refuse":
                return Verdict(None, f"guard: {why} (stale_policy refuse)")
            event = self._event(drone_id, cmd=text, reason=f"{why}: passed unchecked (stale_policy warn)")
            return Verdict(command, events=(event,))
        if name == "rc":
            return self._check_rc(drone_id, seen, command, now)
        # From the pose, and from each end of the moves accepted before (their intent): all must be clear.
        starts = self._starts(seen)
        ends: dict[Vec3, None] = {}
        longest = 0.0
        for k, (start, yaw) in enumerate(starts):
            paths_ = self._paths(start, yaw, command)
            if not paths_:
                pad = " or ".join(sdk.pads_of(name, command.args))
                reach = self.params.pad_reach_m
                return Verdict(
                    None,
                    f"guard: {text}: no pad {pad} of the map within {reach:g} m, so where it flies is not known",
                )
            for points in paths_:
                conflict = self.worldmap.path_conflict(points, self.params.margin_m)
                if conflict is None:
                    conflict = self._crowding(drone_id, points, now)
                if conflict is not None:
                    return Verdict(None, f"guard: {text} {conflict}")
                if k > 0 or len(starts) == 1:  # where it ends: from the intent's ends, else from the pose
                    ends[_cm(points[-1])] = None
                longest = max(longest, _length(points))
        if len(ends) > MAX_ENDS:
            return Verdict(
                None,
                f"guard: {text}: after the pad-frame moves before it the drone may end in {len(ends)} places; "
                "wait for its pose to show where it is",
            )
        seen.plans, seen.plan_at = tuple(ends), now
        seen.rc = None
        seen.intent = tuple(ends)
        self._extend_intent(seen, longest / _INTENT_SPEED_MPS)
        return Verdict(command)

    def tick(self, now: float, flying: Mapping[str, bool]) -> list[tuple[str, Command, Event]]:
        """Interventions for the served drones (`flying` by id): what to submit, and why."""
        if now < self.next_check:
            return []
        self.next_check = now + self.params.check_s
        out: list[tuple[str, Command, Event]] = []
        for drone_id, airborne in flying.items():
            seen = self._fresh(drone_id, now)
            blind = self.seen.get(drone_id) if seen is None else None
            if airborne and blind is not None and blind.rc is not None:
                # its pose went stale under a non-zero stick: flown blind, so held as a stale rc is
                blind.rc = None
                reason = (
                    f"rc: no fresh twin pose of drone {drone_id} (stale_policy {self.params.stale_policy})"
                )
                if self.params.stale_policy == "refuse":
                    out.append((drone_id, HOVER, self._event(drone_id, action="hover", reason=reason)))
                continue
            if seen is None or not airborne:
                if seen is not None:
                    seen.outside_since, seen.landing = None, False
                continue
            # the floor is where flights start and end; the paths a command plans are kept above it
            outside = self.worldmap.fence_margin(_xyz(seen.pose), floor=False)
            if outside < 0.0:
                out += self._outside(drone_id, seen, -outside, now)
                continue
            seen.outside_since, seen.landing = None, False
            if seen.rc is not None:
                why = self._rc_conflict(drone_id, seen, seen.rc)
                if why is not None:
                    seen.rc = None
                    out.append((drone_id, HOVER, self._event(drone_id, action="hover", reason=f"rc {why}")))
        return out

    # ---- rules -------------------------------------------------------------

    def _check_rc(self, drone_id: str, seen: _Seen, command: Command, now: float) -> Verdict:
        a, b, c, _ = (int(v) / 100.0 for v in command.args)
        p = self.params
        body = (b * p.rc_speed_mps, -a * p.rc_speed_mps, c * p.rc_vertical_mps)
        why = None
        for start, yaw in self._starts(seen):
            velocity = _to_world(yaw, body)
            why = why or self._rc_conflict(drone_id, seen, velocity, start)
        if why is None:
            seen.rc = velocity  # the heading of the accepted turns: the one the stick flies
            return Verdict(command)
        seen.rc = None
        event = self._event(drone_id, cmd=command.sdk_text(), action="hover", reason=f"rc {why}")
        return Verdict(HOVER, f"guard: rc {why}: held with a hover", (event,))

    def _rc_conflict(
        self, drone_id: str, seen: _Seen, velocity: Vec3, here: Vec3 | None = None
    ) -> str | None:
        p = self.params
        here = _xyz(seen.pose) if here is None else here
        ahead = tuple(h + v * p.lookahead_s for h, v in zip(here, velocity))
        conflict = self.worldmap.path_conflict([here, ahead], p.margin_m)  # type: ignore[list-item]
        if conflict is not None:
            return f"{conflict} within {p.lookahead_s:g} s"
        for other_id, other, reach in self._neighbours(drone_id):
            there = _xyz(other.pose)
            # a stale pose's velocity is as old as the pose: its reach stands for wherever it went
            theirs = (0.0, 0.0, 0.0) if other.pose.stale else (other.pose.vx, other.pose.vy, other.pose.vz)
            closest = _closest_approach(here, velocity, there, theirs, p.lookahead_s)
            now_apart = _dist(here, there)
            if closest < p.separation_m + reach and closest < now_apart - 1e-6:
                return f"converges on drone {other_id} ({closest:.2f} m within {p.lookahead_s:g} s{_grown(reach)})"
        return None

    def _crowding(self, drone_id: str, points: Sequence[Vec3], now: float) -> str | None:
        p = self.params
        for other_id, other, reach in self._neighbours(drone_id):
            if self._on_the_ground(other.pose):
                continue
            spots = [_xyz(other.pose)]
            if now - other.plan_at <= p.plan_memory_s:
                spots += other.plans
            for spot in spots:
                d = min(_segment_distance(a, b, spot) for a, b in zip(points, points[1:]))
                # already that close (drones start 1.2 m apart): only a path that closes in is refused
                if d < p.separation_m + reach and d < _dist(points[0], spot) - 1e-6:
                    return (
                        f"comes within {d:.2f} m of drone {other_id} "
                        f"(separation {p.separation_m:g} m{_grown(reach)})"
                    )
        return None

    def _neighbours(self, drone_id: str) -> list[tuple[str, _Seen, float]]:
        """The other drones, each with how far it can have flown beyond its pose (m)."""
        p = self.params
        out = []
        for other_id, other in self.seen.items():
            age = self._age(other.pose)
            if other_id == drone_id or age > p.plan_memory_s:
                continue
            out.append((other_id, other, p.max_speed_mps * (age + p.pose_lag_s)))
        return out

    def _outside(self, drone_id: str, seen: _Seen, by: float, now: float) -> list[tuple[str, Command, Event]]:
        reason = f"outside the fence by {by:.2f} m"
        if seen.outside_since is None:
            seen.outside_since = now
            seen.rc = None
            return [(drone_id, STOP, self._event(drone_id, action="hover", reason=reason))]
        if not seen.landing and now - seen.outside_since >= self.params.outside_hover_s:
            seen.landing = True
            return [(drone_id, LAND, self._event(drone_id, action="land", reason=reason))]
        return []

    # ---- helpers -------------------------------------------------------------

    def _event(self, drone_id: str, reason: str, cmd: str | None = None, action: str | None = None) -> Event:
        return Events(drone_id, self.clock).of("guard", cmd=cmd, reason=reason, action=action)

    def _on_the_ground(self, pose: Pose) -> bool:
        if pose.flight_state is FlightState.STANDBY:
            return True
        low = pose.z - self.worldmap.fence.floor < self.params.ground_m
        return pose.flight_state is FlightState.UNKNOWN and low

    def _age(self, pose: Pose) -> float:
        return max(0.0, self.clock() - pose.t)

    def _starts(self, seen: _Seen) -> list[tuple[Vec3, float]]:
        """Where a new command starts from: the pose, and each place the intent may end at (the last)."""
        here = (_xyz(seen.pose), seen.pose.yaw)
        if not seen.intent and seen.intent_yaw is None:
            return [here]
        yaw = seen.intent_yaw if seen.intent_yaw is not None else here[1]
        return [here, *((end, yaw) for end in (seen.intent or (here[0],)))]

    def _turned(self, drone_id: str, degrees: int) -> None:
        seen = self.seen.get(drone_id)
        if seen is None:
            return
        yaw = seen.pose.yaw if seen.intent_yaw is None else seen.intent_yaw
        seen.intent_yaw = (yaw + degrees + 180.0) % 360.0 - 180.0
        self._extend_intent(seen, abs(degrees) / _INTENT_TURN_DPS)

    def _extend_intent(self, seen: _Seen, duration_s: float) -> None:
        seen.intent_until = max(seen.intent_until, self.clock()) + duration_s + _INTENT_SETTLE_S

    def _fresh(self, drone_id: str, now: float) -> _Seen | None:
        seen = self.seen.get(drone_id)
        if seen is None or seen.pose.stale or now - seen.at > self.params.pose_max_age_s:
            return None
        return seen

    def _rc(self, drone_id: str, velocity: Vec3 | None) -> None:
        seen = self.seen.get(drone_id)
        if seen is not None:
            seen.rc = velocity

    def _paths(self, here: Vec3, yaw: float, command: Command) -> list[list[Vec3]]:
        """The paths the command may fly from `here` at heading `yaw`: one in the drone's own frame;
        in a pad's frame one per pad of that number and heading it may lie at (none: not in the map)."""
        name, args = command.cmd, command.args
        if name == "takeoff":
            low = max(here[2], self.worldmap.fence.floor)
            return [[(here[0], here[1], low), (here[0], here[1], max(low, self.params.takeoff_height_m))]]
        pad = sdk.pad_of(name, args)
        ints = [int(v) for v in args if isinstance(v, int)]
        if pad is None:
            return [_offset(here, [_to_world(yaw, b) for b in _body_legs(name, args, ints)])]
        out: list[list[Vec3]] = []
        for spot in self._pads(pad, here):
            origin = (spot.x, spot.y, self.worldmap.fence.floor)
            for k in range(PAD_HEADINGS):
                heading = 360.0 * k / PAD_HEADINGS
                path = self._pad_path(here, origin, heading, name, args, ints)
                if path:
                    out.append(path)
        return out

    def _pads(self, pad: str, near: Vec3) -> list[Pad]:
        """The map's pads within pad_reach_m of `near` that a pad argument can mean: that number, or any
        for `m-1` (the first seen) and `m-2` (the nearest)."""
        reach = self.params.pad_reach_m
        return [
            p
            for p in self.worldmap.pads
            if (pad in ("m-1", "m-2") or f"m{p.mid}" == pad)
            and math.hypot(p.x - near[0], p.y - near[1]) <= reach
        ]

    def _pad_path(
        self,
        here: Vec3,
        origin: Vec3,
        heading: float,
        name: str,
        args: tuple[int | str, ...],
        ints: list[int],
    ) -> list[Vec3]:
        """One path of a command in a pad's frame, the pad at `origin` with its rocket at `heading`."""

        def in_world(p_cm: Sequence[int]) -> Vec3:
            d = _to_world(heading, (p_cm[0] / 100.0, p_cm[1] / 100.0, p_cm[2] / 100.0))
            return (origin[0] + d[0], origin[1] + d[1], origin[2] + d[2])

        if name == "go":
            return [here, in_world(ints[:3])]
        if name == "curve":
            p1, p2 = in_world(ints[0:3]), in_world(ints[3:6])
            rel = [tuple(round((q[i] - here[i]) * 100.0) for i in range(3)) for q in (p1, p2)]
            legs = paths.curve_waypoints(rel[0], rel[1])  # type: ignore[arg-type]
            return _offset(here, [tuple(w.tolist()) for w in legs])
        # jump: to the point in mid1's frame, then over the nearest mid2 of the map at that height
        there = in_world(ints[:3])
        second = self._pads(str(args[6]), there)
        if not second:
            return []  # no such pad near the point: nothing says where the drone goes from there
        over = min(second, key=lambda p: math.hypot(p.x - there[0], p.y - there[1]))
        return [here, there, (over.x, over.y, there[2])]


def guarded_submit(
    guard: Guard | None, safety: DroneSafety, drone_id: str, payload: bytes, now: float
) -> list[Action]:
    """The driver's hook where a command from tello/<id>/cmd is accepted: the guard's verdict first."""
    decoded = codec.decode_command(payload)  # once: the command's most costly step before its datagram
    if guard is None or isinstance(decoded, codec.Rejection):
        return safety.submit_decoded(decoded, now)
    verdict = guard.check(drone_id, decoded, now)
    out: list[Action] = list(verdict.events)
    if verdict.command is not decoded:  # refused, or held with a hover: the caller's command ends here
        out += safety.reject(verdict.refusal or "guard", decoded.sdk_text(), decoded.token, decoded.source)
    if verdict.command is None:
        return out
    return out + safety.submit(verdict.command, now)


def guard_tick(
    guard: Guard | None, safeties: Mapping[str, DroneSafety], now: float
) -> dict[str, list[Action]]:
    """The guard's periodic interventions, submitted through each drone's safety core."""
    if guard is None:
        return {}
    out: dict[str, list[Action]] = {}
    flying = {i: s.fs.flying for i, s in safeties.items()}
    for drone_id, command, event in guard.tick(now, flying):
        out.setdefault(drone_id, []).extend([event, *safeties[drone_id].submit(command, now)])
    return out


def _body_legs(name: str, args: tuple[int | str, ...], ints: list[int]) -> list[Vec3]:
    """A command's waypoints in the drone's own frame (m, x forward, y left, z up)."""
    if name in _BODY:
        return [tuple(ints[0] / 100.0 * u for u in _BODY[name])]  # type: ignore[list-item]
    if name == "flip":
        fx, fy = _FLIP[str(args[0])]
        return [(fx * FLIP_REACH_M, fy * FLIP_REACH_M, FLIP_REACH_M)]
    if name == "go":
        return [tuple(w.tolist()) for w in paths.go_waypoints(ints[0], ints[1], ints[2])]
    legs = paths.curve_waypoints((ints[0], ints[1], ints[2]), (ints[3], ints[4], ints[5]))
    return [tuple(w.tolist()) for w in legs]


def _cm(p: Vec3) -> Vec3:
    """A point to the centimetre: ends that differ by less are one place."""
    return (round(p[0], 2), round(p[1], 2), round(p[2], 2))


def _offset(here: Vec3, steps: Sequence[Vec3]) -> list[Vec3]:
    return [here, *((here[0] + d[0], here[1] + d[1], here[2] + d[2]) for d in steps)]


def _xyz(pose: Pose) -> Vec3:
    return (pose.x, pose.y, pose.z)


def _to_world(yaw_deg: float, body: Vec3) -> Vec3:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return (c * body[0] - s * body[1], s * body[0] + c * body[1], body[2])


def _dist(a: Vec3, b: Vec3) -> float:
    return math.dist(a, b)


def _segment_distance(a: Vec3, b: Vec3, p: Vec3) -> float:
    av, bv, pv = np.asarray(a), np.asarray(b), np.asarray(p)
    ab = bv - av
    denom = float(ab @ ab)
    t = 0.0 if denom < 1e-12 else min(1.0, max(0.0, float((pv - av) @ ab) / denom))
    return float(np.linalg.norm(av + t * ab - pv))


def _closest_approach(p1: Vec3, v1: Vec3, p2: Vec3, v2: Vec3, horizon: float) -> float:
    """Least distance of two points moving at constant velocity over [0, horizon] s."""
    dp = np.asarray(p2) - np.asarray(p1)
    dv = np.asarray(v2) - np.asarray(v1)
    denom = float(dv @ dv)
    t = 0.0 if denom < 1e-12 else min(horizon, max(0.0, -float(dp @ dv) / denom))
    return float(np.linalg.norm(dp + t * dv))


def _length(points: Sequence[Vec3]) -> float:
    return sum(_dist(a, b) for a, b in zip(points, points[1:]))


def _angle(a_deg: float, b_deg: float) -> float:
    return abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


def _grown(reach: float) -> str:
    return f" + {reach:.2f} m it may have flown" if reach >= 0.005 else ""
