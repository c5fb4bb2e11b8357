"""The guard, measured: randomized 3-drone flights in a room with obstacles, guard off vs guard on.

Each flight is three drones taking off together in a 4 m x 4 m room, 2.5 m
high, with a pillar, a table and a crate, each drone flying its own random
sequence of SDK-valid commands (moves, turns, `go`, `curve` and `rc` bursts;
nothing in them knows the map), then landing. Every sequence is flown twice
at the same time in one stack, by drones in two rooms with the same layout:
once through a driver without a map (the guard off: the baseline) and once
through a driver with the map (the guard on). What happened comes from the
sim's truth, never from the twin: collisions with the room's obstacles
(`collision` in tello/<id>/sim/truth), fence breaches (a drone touching a
wall or the ceiling of its room), separation violations (two drones of one
flight closer than the guard's `separation_m`, 1.0 m, at any instant, from
their truths interpolated on a 20 Hz grid), and how many commands the guard
refused and how often it hovered a drone.

The sim runs in real time (it has no time-scale option), so flights run in
parallel: a batch of --parallel flights is 2 x 3 x --parallel drones in one
sim, two drivers and one twin, their rooms side by side along y and parted
by 1 m thick solid walls (obstacles of the map: a drone that hits one has
left its room, a fence breach). The fence is the outer boundary; each room
has fence on two or three of its sides and walls of the map on the others,
so both of the guard's rules (fence and obstacle) keep a drone in its room.
The walls are thick enough that a guarded drone (0.3 m margin) is never
within 1 m of a drone in the next room. Each batch starts a fresh stack, so
every flight starts from the map's start points.

    python bench/guard.py [--flights 100] [--parallel 10] [--steps 6] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import reporting  # noqa: E402
from bench.stack import Stack, open_session, private_bases, wait_alive  # noqa: E402
from common import keys, readout  # noqa: E402
from common.models import Collision, Command, Event, Pose, SimTruth  # noqa: E402
from common.session import decoded  # noqa: E402
from tello_twin.connection import Connection, DroneLink  # noqa: E402

SOURCE = "bench-guard"
ROOM = 4.0  # m, each room is ROOM x ROOM
WALL = 1.0  # m between two rooms
CEILING = 2.5
SEPARATION_M = 1.0  # the guard's default separation_m (services/driver/guard.py)
DRONES = 3  # per flight
STARTS = ((0.8, 0.8), (0.8, 2.0), (0.8, 3.2))  # in the room's own corner frame; facing +x
GRID_HZ = 20.0
CONTACT_GAP_S = 1.0
COMMAND_TIMEOUT_S = 30.0
RC_PERIOD_S = 0.1
LANDING_MPS = 0.5  # a contact under `land` at most this fast is a touchdown (the sim lands at 0.5 m/s)
FLIGHT_LIMIT_S = 240.0  # a flight's sequences must end by then, or the batch is reported as cut


# ---- the room and its map ------------------------------------------------------------


def _box(x0: float, y0: float, x1: float, y1: float) -> list[list[list[float]]]:
    return [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]


def room_y0(room: int) -> float:
    return room * (ROOM + WALL)


def drone_id(room: int, k: int) -> str:
    return str(room * DRONES + k + 1)


def room_map(rooms: int) -> dict[str, object]:
    """The GeoJSON map (docs/map.md) of `rooms` rooms side by side, each with the same obstacles."""

    def feature(fid: str, props: dict[str, object], geometry: dict[str, object]) -> dict[str, object]:
        return {"type": "Feature", "id": fid, "properties": props, "geometry": geometry}

    width = rooms * ROOM + (rooms - 1) * WALL
    features = [
        feature(
            "fence",
            {"kind": "fence", "floor": 0.0, "ceiling": CEILING, "walls": True},
            {"type": "Polygon", "coordinates": _box(0.0, 0.0, ROOM, width)},
        )
    ]
    for r in range(rooms):
        y0 = room_y0(r)
        features += [
            feature(
                f"pillar-{r}",
                {"kind": "obstacle", "top": CEILING, "size": [0.5, 0.5]},
                {"type": "Point", "coordinates": [2.4, y0 + 2.0]},
            ),
            feature(
                f"table-{r}",
                {"kind": "obstacle", "top": 0.8},
                {"type": "Polygon", "coordinates": _box(2.6, y0 + 0.3, 3.6, y0 + 1.1)},
            ),
            feature(
                f"crate-{r}",
                {"kind": "obstacle", "top": 1.2, "size": [0.6, 0.6]},
                {"type": "Point", "coordinates": [3.2, y0 + 3.2]},
            ),
        ]
        if r < rooms - 1:
            features.append(
                feature(
                    f"wall-{r}",
                    {"kind": "obstacle", "top": CEILING},
                    {"type": "Polygon", "coordinates": _box(0.0, y0 + ROOM, ROOM, y0 + ROOM + WALL)},
                )
            )
        for k, (x, y) in enumerate(STARTS):
            features.append(
                feature(
                    f"start-{drone_id(r, k)}",
                    {"kind": "start", "drone": drone_id(r, k)},
                    {"type": "Point", "coordinates": [x, y0 + y]},
                )
            )
    return {"type": "FeatureCollection", "name": "guard-rooms", "features": features}


# ---- random flights ----------------------------------------------------------------------


@dataclass(frozen=True)
class Step:
    text: str
    burst_s: float = 0.0  # an rc burst: `text` repeated every RC_PERIOD_S this long, then a zero rc


def _valid(text: str) -> bool:
    try:
        Command.from_text(text)
    except ValueError:
        return False
    return True


def random_step(rng: random.Random) -> Step:
    """One SDK-valid command; nothing here knows the map or the other drones."""
    while True:
        kind = rng.choices(("move", "turn", "go", "curve", "rc"), weights=(4, 1, 2, 1, 2))[0]
        if kind == "move":
            direction = rng.choice(("forward", "back", "left", "right", "up", "down"))
            top = 150 if direction in ("up", "down") else 300
            step = Step(f"{direction} {rng.randint(20, top)}")
        elif kind == "turn":
            step = Step(f"{rng.choice(('cw', 'ccw'))} {rng.randint(30, 180)}")
        elif kind == "go":
            x, y, z = rng.randint(-300, 300), rng.randint(-300, 300), rng.randint(-80, 80)
            step = Step(f"go {x} {y} {z} {rng.randint(50, 100)}")
        elif kind == "curve":
            p1 = (rng.randint(-150, 150), rng.randint(-150, 150), rng.randint(-40, 40))
            p2 = (rng.randint(-250, 250), rng.randint(-250, 250), rng.randint(-60, 60))
            step = Step(f"curve {p1[0]} {p1[1]} {p1[2]} {p2[0]} {p2[1]} {p2[2]} {rng.randint(30, 60)}")
        else:
            a, b, c = (rng.choice((-1, 1)) * rng.randint(30, 100) for _ in range(3))
            c = c // 2  # climbing at full stick for seconds would find the ceiling every time
            step = Step(f"rc {a} {b} {c} 0", burst_s=round(rng.uniform(1.0, 2.5), 1))
        if _valid(step.text):
            return step


def flight_plan(seed: int, flight: int, steps: int) -> list[list[Step]]:
    """The three drones' sequences of one flight: take off, `steps` random commands, land."""
    plans = []
    for k in range(DRONES):
        rng = random.Random(f"{seed}/{flight}/{k}")
        plans.append([Step("takeoff"), *(random_step(rng) for _ in range(steps)), Step("land")])
    return plans


# ---- flying -------------------------------------------------------------------------------


@dataclass
class Sent:
    t: float  # Unix s
    text: str
    outcome: str  # done, rejected, failed, ... (common.outcome), `sent` for rc put without waiting


@dataclass
class Pilot:
    """One drone's sequence, flown from its own thread: each command waits for its outcome."""

    link: DroneLink
    plan: list[Step]
    sent: list[Sent] = field(default_factory=list)

    def fly(self) -> None:
        for step in self.plan:
            if step.burst_s > 0.0:
                end = time.monotonic() + step.burst_s
                while time.monotonic() < end:
                    self._put(step.text)
                    time.sleep(RC_PERIOD_S)
                self._send("rc 0 0 0 0")
            else:
                self._send(step.text)

    def _command(self, text: str) -> Command:
        return Command.from_text(text, source=SOURCE, token=self.link.new_token())

    def _put(self, text: str) -> None:
        self.sent.append(Sent(time.time(), text, "sent"))
        self.link.put(self._command(text))

    def _send(self, text: str) -> None:
        at = time.time()
        command = self._command(text)
        try:
            outcome = self.link.submit(command).result(timeout=COMMAND_TIMEOUT_S)
            self.sent.append(Sent(at, text, outcome.kind))
        except TimeoutError:
            assert command.token is not None
            self.link.forget(command.token)
            self.sent.append(Sent(at, text, "timeout"))


@dataclass
class Recorder:
    """Every truth and event of the batch, as they arrive (Zenoh threads)."""

    truths: dict[str, list[SimTruth]] = field(default_factory=dict)
    events: dict[str, list[Event]] = field(default_factory=dict)
    poses: set[str] = field(default_factory=set)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_truth(self, truth: SimTruth) -> None:
        with self.lock:
            self.truths.setdefault(truth.id, []).append(truth)

    def on_event(self, event: Event) -> None:
        with self.lock:
            self.events.setdefault(event.id, []).append(event)

    def on_pose(self, pose: Pose) -> None:
        if not pose.stale:
            with self.lock:
                self.poses.add(pose.id)


# ---- scoring ------------------------------------------------------------------------------


@dataclass
class Incident:
    flight: int
    drone: str
    t: float  # s since the flight's start
    kind: str  # collision, breach, separation
    what: str
    last_command: str | None  # the drone's last command sent before it, and its outcome
    context: list[str] = field(default_factory=list)  # the drones' commands and guard decisions until then


@dataclass
class Score:
    flights: int = 0
    commands: int = 0
    collisions: int = 0
    landed_on: int = 0  # touchdowns on an obstacle's top under `land` (not collisions: see _landed_on)
    crashes: int = 0  # hard hits (motors off) among collisions and breaches
    fence_breaches: int = 0
    separation_violations: int = 0
    min_separation_m: float = math.inf
    refused: int = 0
    rc_hovers: int = 0
    fence_hovers: int = 0
    fence_lands: int = 0
    warnings: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)
    incidents: list[Incident] = field(default_factory=list)


def _last_command(sent: Sequence[Sent], t: float) -> str | None:
    before = [s for s in sent if s.t <= t]
    return f"{before[-1].text} ({before[-1].outcome})" if before else None


def _landed_on(hit: Collision, sent: Sequence[Sent]) -> bool:
    """A soft touchdown on an obstacle's top while the drone's last command is `land`.

    `land` descends straight down onto whatever is below, as a real Tello's does; the guard never
    refuses a landing (a pilot's way down is never blocked), so a drone told to land above the table
    lands on it. That is the landing the pilot asked for, not a collision the guard let through; it is
    counted apart (and listed), and only when soft: a hard hit under `land` stays a collision."""
    before = [s for s in sent if s.t <= hit.t]
    return bool(before) and before[-1].text == "land" and not hit.crashed and hit.speed <= LANDING_MPS


def _context(
    ids: Sequence[str], pilots: dict[str, Pilot], events: dict[str, list[Event]], t0: float, t: float
) -> list[str]:
    """What the drones were told and what the guard did, up to `t` (s since the flight's start)."""
    lines: list[tuple[float, str]] = []
    for i in ids:
        lines += [
            (s.t, f"{i} {s.text} -> {s.outcome}") for s in pilots[i].sent if s.t <= t and s.outcome != "sent"
        ]
        lines += [
            (e.t, f"{i} guard {line}") for e in events.get(i, []) if e.t <= t and (line := readout.guard(e))
        ]
    return [f"{at - t0:6.2f} {text}" for at, text in sorted(lines)]


def contacts(truths: Sequence[SimTruth], t0: float, t1: float) -> list[Collision]:
    """The drone's collisions in [t0, t1], one per contact: the sim reports a hit on every physics step
    a drone keeps pushing into something, so hits on the same thing less than CONTACT_GAP_S apart are one."""
    out: list[Collision] = []
    last: Collision | None = None
    for truth in truths:
        hit = truth.collision
        if hit is None or not t0 <= hit.t <= t1 or (last is not None and hit.t <= last.t):
            continue
        if last is None or hit.what != last.what or hit.t - last.t > CONTACT_GAP_S:
            out.append(hit)
        elif hit.crashed and not out[-1].crashed:
            out[-1] = hit  # the same contact turned into a crash
        last = hit
    return out


def _airborne_track(truths: Sequence[SimTruth]) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([s.t for s in truths])
    xyz = np.array([(s.x, s.y, s.z if s.flying else math.nan) for s in truths])
    return t, xyz


def separations(
    tracks: dict[str, list[SimTruth]], t0: float, t1: float
) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """Per pair of drones: the grid times and their distance there (NaN where either is on the ground)."""
    grid = np.arange(t0, t1, 1.0 / GRID_HZ)
    at: dict[str, np.ndarray] = {}
    for i, truths in tracks.items():
        if len(truths) < 2:
            continue
        t, xyz = _airborne_track(truths)
        cols = [np.interp(grid, t, xyz[:, c], left=math.nan, right=math.nan) for c in range(3)]
        at[i] = np.column_stack(cols)
    out = []
    ids = sorted(at)
    for n, a in enumerate(ids):
        for b in ids[n + 1 :]:
            out.append((a, b, grid, np.linalg.norm(at[a] - at[b], axis=1)))
    return out


def score_flight(
    score: Score,
    flight: int,
    ids: Sequence[str],
    pilots: dict[str, Pilot],
    rec: Recorder,
    t0: float,
    t1: float,
    detail: bool,
) -> None:
    """Add one flight's figures to `score`; `detail`: each incident with its drones' commands and guard decisions."""
    score.flights += 1
    with rec.lock:
        tracks = {i: list(rec.truths.get(i, [])) for i in ids}
        events = {i: list(rec.events.get(i, [])) for i in ids}
    for i in ids:
        pilot = pilots[i]
        score.commands += len(pilot.sent)
        for s in pilot.sent:
            score.outcomes[s.outcome] = score.outcomes.get(s.outcome, 0) + 1
        for hit in contacts(tracks[i], t0, t1):
            breach = hit.what in ("wall", "ceiling") or hit.what.startswith("obstacle wall-")
            landed = not breach and _landed_on(hit, pilot.sent)
            if breach:
                score.fence_breaches += 1
            elif landed:
                score.landed_on += 1
            else:
                score.collisions += 1
            score.crashes += int(hit.crashed)
            score.incidents.append(
                Incident(
                    flight,
                    i,
                    round(hit.t - t0, 2),
                    "breach" if breach else "landed-on" if landed else "collision",
                    f"{hit.what} at {hit.speed:.2f} m/s" + (" (crashed)" if hit.crashed else ""),
                    _last_command(pilot.sent, hit.t),
                    _context(ids, pilots, events, t0, hit.t) if detail else [],
                )
            )
        for event in events[i]:
            if readout.guard_refusal(event):
                score.refused += 1
            elif event.type == "guard":
                reason = event.reason or ""
                if event.action == "hover" and reason.startswith("rc"):
                    score.rc_hovers += 1
                elif event.action == "hover":
                    score.fence_hovers += 1
                elif event.action == "land":
                    score.fence_lands += 1
                else:
                    score.warnings += 1
    for a, b, grid, dist in separations(tracks, t0, t1):
        flying = ~np.isnan(dist)
        if not flying.any():
            continue
        score.min_separation_m = min(score.min_separation_m, float(np.nanmin(dist[flying])))
        close = np.where(flying, dist < SEPARATION_M, False)
        entries = np.flatnonzero(close & ~np.concatenate(([False], close[:-1])))
        score.separation_violations += len(entries)
        for k in entries:
            t = float(grid[k])
            score.incidents.append(
                Incident(
                    flight,
                    f"{a}+{b}",
                    round(t - t0, 2),
                    "separation",
                    f"{float(np.nanmin(dist[k : k + int(GRID_HZ * 5)])):.2f} m apart",
                    f"{a}: {_last_command(pilots[a].sent, t)}; {b}: {_last_command(pilots[b].sent, t)}",
                    _context((a, b), pilots, events, t0, t) if detail else [],
                )
            )


# ---- one batch ----------------------------------------------------------------------------


@dataclass
class BatchTiming:
    flights: list[int]
    setup_s: float
    flying_s: float
    cut: bool  # some sequence had not ended within FLIGHT_LIMIT_S


def run_batch(
    flights: Sequence[int], seed: int, steps: int, scores: dict[str, Score], map_dir: Path
) -> BatchTiming:
    """Fly `flights` in parallel: room k guarded, room len(flights)+k the same sequences unguarded."""
    started = time.monotonic()
    n = len(flights)
    rooms = 2 * n
    map_path = map_dir / f"rooms-{rooms}.geojson"
    map_path.write_text(json.dumps(room_map(rooms)))
    guarded = [drone_id(r, k) for r in range(n) for k in range(DRONES)]
    unguarded = [drone_id(r, k) for r in range(n, rooms) for k in range(DRONES)]
    every = guarded + unguarded
    bases = private_bases()
    with Stack(f"guard{flights[0]}") as stack:
        endpoint = stack.router()
        m = str(map_path)
        addresses = ("--drone-ip", bases.sim, "--local-ip", bases.driver, "--state-port", "8890")
        stack.service(
            "services.sim",
            *("--drones", str(len(every)), "--ip", bases.sim, "--port", "8889", "--state-port", "8890"),
            *("--map", m, "--seed", str(seed + flights[0])),
        )
        stack.service("services.driver", "--id", *guarded, *addresses, "--map", m)
        stack.service("services.driver", "--id", *unguarded, *addresses)
        stack.service("services.twin", "--drones", str(len(every)), "--map", m, "--record-dir", str(map_dir))
        rec = Recorder()
        with open_session(endpoint) as session:
            subs = [
                session.declare_subscriber(keys.sim_truth(keys.ANY), decoded(SimTruth, rec.on_truth)),
                session.declare_subscriber(keys.events(keys.ANY), decoded(Event, rec.on_event)),
                session.declare_subscriber(keys.twin_pose(keys.ANY), decoded(Pose, rec.on_pose)),
            ]
            try:
                wait_alive(session, every, "driver", timeout=60.0)
                wait_alive(session, every, "twin", timeout=60.0)
                deadline = time.monotonic() + 60.0
                while len(rec.poses) < len(every) and time.monotonic() < deadline:
                    time.sleep(0.2)
                stack.check_alive()
                timing = _fly(endpoint, flights, seed, steps, scores, rec, started)
                stack.check_alive()
            finally:
                for sub in subs:
                    sub.undeclare()
    return timing


def _fly(
    endpoint: str,
    flights: Sequence[int],
    seed: int,
    steps: int,
    scores: dict[str, Score],
    rec: Recorder,
    started: float,
) -> BatchTiming:
    n = len(flights)
    conn = Connection(endpoint)
    try:
        tokens = []
        pilots: dict[str, Pilot] = {}
        for k, flight in enumerate(flights):
            for k_drone, plan in enumerate(flight_plan(seed, flight, steps)):
                for room in (k, n + k):  # guarded, unguarded: the same sequence
                    i = drone_id(room, k_drone)
                    tokens.append(conn.declare_controller(i, SOURCE))
                    pilots[i] = Pilot(conn.link(i), plan)
        setup_s = time.monotonic() - started
        t0 = time.time()
        threads = [threading.Thread(target=p.fly, name=f"pilot-{i}", daemon=True) for i, p in pilots.items()]
        for th in threads:
            th.start()
        limit = time.monotonic() + FLIGHT_LIMIT_S
        for th in threads:
            th.join(max(0.0, limit - time.monotonic()))
        cut = any(th.is_alive() for th in threads)
        time.sleep(1.0)  # the last truths and events
        t1 = time.time()
        for k, flight in enumerate(flights):
            for name, room in (("guard_on", k), ("guard_off", n + k)):
                ids = [drone_id(room, j) for j in range(DRONES)]
                score_flight(scores[name], flight, ids, pilots, rec, t0, t1, detail=name == "guard_on")
        for token in tokens:
            token.undeclare()
        return BatchTiming(list(flights), round(setup_s, 1), round(t1 - t0, 1), cut)
    finally:
        conn.close()


# ---- the run --------------------------------------------------------------------------------


def run(flights: int, parallel: int, steps: int, seed: int, budget_s: float | None) -> dict[str, object]:
    scores = {"guard_off": Score(), "guard_on": Score()}
    batches: list[BatchTiming] = []
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench-guard-") as tmp:
        for first in range(0, flights, parallel):
            if budget_s is not None and batches and time.monotonic() - started > budget_s:
                break
            ids = list(range(first, min(flights, first + parallel)))
            batch = run_batch(ids, seed, steps, scores, Path(tmp))
            batches.append(batch)
            print(
                f"flights {ids[0]}-{ids[-1]}: setup {batch.setup_s} s, flying {batch.flying_s} s"
                + (" (CUT)" if batch.cut else ""),
                flush=True,
            )
    flown = sum(len(b.flights) for b in batches)
    result: dict[str, object] = {
        "flights_asked": flights,
        "flights_flown": flown,
        "drones_per_flight": DRONES,
        "steps_per_drone": steps,
        "parallel": parallel,
        "seed": seed,
        "separation_m": SEPARATION_M,
        "room": {"size_m": [ROOM, ROOM], "ceiling_m": CEILING, "obstacles": ["pillar", "table", "crate"]},
        "wall_time_s": round(time.monotonic() - started, 1),
        "batches": [asdict(b) for b in batches],
        "cut_batches": sum(b.cut for b in batches),
    }
    for name, score in scores.items():
        data = asdict(score)
        data["min_separation_m"] = (
            None if math.isinf(score.min_separation_m) else round(score.min_separation_m, 3)
        )
        result[name] = data
    on = scores["guard_on"]
    result["goal_met"] = on.collisions == 0 and on.fence_breaches == 0 and on.separation_violations == 0
    return result


def report(result: dict[str, object]) -> None:
    rows = []
    for name in ("guard_off", "guard_on"):
        s: dict[str, object] = result[name]  # type: ignore[assignment]
        rows.append(
            [
                name,
                s["flights"],
                s["commands"],
                s["collisions"],
                s["landed_on"],
                s["fence_breaches"],
                s["separation_violations"],
                s["crashes"],
                s["min_separation_m"],
                s["refused"],
                s["rc_hovers"],
                s["fence_hovers"],
            ]
        )
    reporting.print_table(
        f"{result['flights_flown']} randomized flights of {DRONES} drones, guard off vs on "
        f"({result['wall_time_s']} s)",
        [
            "run",
            "flights",
            "commands",
            "collisions",
            "landed on",
            "breaches",
            "sep. viol.",
            "crashes",
            "min sep m",
            "refused",
            "rc hovers",
            "fence hovers",
        ],
        rows,
    )
    on: dict[str, object] = result["guard_on"]  # type: ignore[assignment]
    incidents: list[dict[str, object]] = on["incidents"]  # type: ignore[assignment]
    for incident in incidents:
        print(f"guard on, let through: {incident}")
    print(
        f"goal (guard on: 0 collisions, 0 breaches, 0 separation violations): {'met' if result['goal_met'] else 'NOT met'}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=100, help="randomized 3-drone flights (default 100)")
    parser.add_argument(
        "--parallel", type=int, default=10, help="flights per batch, in one stack (default 10)"
    )
    parser.add_argument(
        "--steps", type=int, default=6, help="random commands per drone and flight (default 6)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--budget",
        type=float,
        metavar="S",
        help="start no new batch after S s (the flights flown are reported)",
    )
    args = parser.parse_args(argv)
    if args.flights < 1 or args.parallel < 1 or args.steps < 1:
        parser.error("--flights, --parallel and --steps must be at least 1")
    result = run(args.flights, args.parallel, args.steps, args.seed, args.budget)
    report(result)
    print(f"wrote {reporting.write_result('guard', result)}")


if __name__ == "__main__":
    main()
