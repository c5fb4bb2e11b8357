"""A six-drone formation mission flown to the end on the sim: time skew between drones per step, separation.

deploy/missions/line-to-triangle.toml on deploy/missions/hall.geojson: six
drones in a row take off together, fly a line, become a triangle (in two
changes) and land, through the whole stack as processes (router, sim with the
map, driver with its guard on the map, twin, mission), wired as run_all.sh
wires them. Each run is started as `tello-cli mission run` starts one.

- skew per step: for every step of every run, the spread (max - min) over the
  drones that got a command in the step of the time its first command
  reached the drone (the sim's kernel receive stamp of the datagram,
  SimTruth.received), and of the time the driver sent it (its `sent` event);
  goal: p99 <= 300 ms;
- separation: the least 3-D distance between two drones over every sim truth
  sample of every run (the other drone's truth interpolated to the sample's
  time); goal: never below the driver guard's `separation_m`.

Each run is a fresh stack, the drones powered on at their start points (the
twins start there too). With --consecutive one stack flies every run: between
two runs a return mission (not measured) flies the formation's changes
backwards to the start points, and the twins' dead-reckoning error adds up
from run to run (`twin_error_after_m`); written to formation_consecutive.json.

    python bench/formation.py [--runs 3] [--quick] [--consecutive]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import measurement, reporting  # noqa: E402
from bench.stack import ROOT, Stack, open_session, private_bases  # noqa: E402
from common import keys  # noqa: E402
from common.missionfile import Formation, Mission, load_mission, run_payload  # noqa: E402
from common.models import Event, MissionStatus, SimTruth  # noqa: E402
from common.session import put_bytes  # noqa: E402
from common.worldmap import load_map  # noqa: E402
from services.driver.config import GuardConfig  # noqa: E402
from services.mission.plan import plan_of  # noqa: E402
from tests.support import Collector, wait_until  # noqa: E402
from tests.support import Stack as Wired  # noqa: E402

MISSION = ROOT / "deploy" / "missions" / "line-to-triangle.toml"
WORLD = ROOT / "deploy" / "missions" / "hall.geojson"
SKEW_GOAL_MS = 300.0
RUN_TIMEOUT_S = 180.0


@dataclass(frozen=True)
class StepSkew:
    run: int
    step: int
    name: str
    drones: int  # drones that got a command in this step
    arrival_ms: float  # spread of the first command's arrival at the drones (sim kernel stamps)
    sent_ms: float  # spread of the driver's sends of those commands


@dataclass(frozen=True)
class Closest:
    distance: float
    pair: tuple[str, str]
    t: float


@dataclass(frozen=True)
class RunResult:
    run: int
    state: str
    reason: str | None
    seconds: float
    skews: list[StepSkew]
    closest: Closest | None
    closest_after_s: float | None  # when the closest approach came, s after the mission was started
    twin_error_m: float  # after the landing: the largest distance between a drone's twin pose and its truth


def _step_of(token: str | int | None) -> tuple[int, int] | None:
    """(run, step) of a mission token `mission-<run>-<step>-<id>-<n>`."""
    parts = str(token).split("-")
    if len(parts) < 5 or parts[0] != "mission":
        return None
    return int(parts[1]), int(parts[2])


def step_skews(
    run: int,
    label: int,
    names: list[str],
    events: dict[str, list[Event]],
    truths: dict[str, list[SimTruth]],
) -> list[StepSkew]:
    """Per step of the service's `run` (reported as run `label`): each drone's first command, sent and received."""
    first_sent: dict[int, dict[str, Event]] = {}
    for drone, evs in events.items():
        for e in evs:
            where = _step_of(e.token)
            if e.type != "sent" or e.attempt != 1 or where is None or where[0] != run:
                continue
            first_sent.setdefault(where[1], {}).setdefault(drone, e)
    out: list[StepSkew] = []
    for step in sorted(first_sent):
        sent = first_sent[step]
        arrivals = [a for a in (_arrival(truths[d], e) for d, e in sent.items()) if a is not None]
        if len(sent) < 2 or len(arrivals) < len(sent):
            continue
        sent_times = [e.t for e in sent.values()]
        out.append(
            StepSkew(
                label,
                step,
                names[step],
                len(sent),
                round(1000.0 * (max(arrivals) - min(arrivals)), 1),
                round(1000.0 * (max(sent_times) - min(sent_times)), 1),
            )
        )
    return out


def _arrival(truths: list[SimTruth], sent: Event) -> float | None:
    """The sim's receive stamp of the first datagram with the sent command's text at or after its send."""
    for truth in truths:
        for r in truth.received:
            if r.text == sent.cmd and r.t >= sent.t - 0.05:
                return r.t
    return None


def closest_approach(truths: dict[str, list[SimTruth]], t0: float, t1: float) -> Closest | None:
    """The least distance between two drones over their truth samples in [t0, t1] (the other interpolated)."""
    tracks: dict[str, np.ndarray] = {}
    for drone, samples in truths.items():
        rows = [(s.t, s.x, s.y, s.z) for s in samples if t0 <= s.t <= t1]
        if len(rows) >= 2:
            tracks[drone] = np.array(rows)
    best: Closest | None = None
    ids = sorted(tracks)
    for i, a in enumerate(ids):
        for b in ids[i + 1 :]:
            ta, tb = tracks[a], tracks[b]
            inside = (ta[:, 0] >= tb[0, 0]) & (ta[:, 0] <= tb[-1, 0])
            at = ta[inside]
            if not len(at):
                continue
            other = np.column_stack([np.interp(at[:, 0], tb[:, 0], tb[:, k]) for k in (1, 2, 3)])
            d = np.linalg.norm(at[:, 1:4] - other, axis=1)
            k = int(np.argmin(d))
            if best is None or float(d[k]) < best.distance:
                best = Closest(round(float(d[k]), 3), (a, b), float(at[k, 0]))
    return best


def return_mission(mission: Mission) -> Mission:
    """The formation's changes backwards, then the start points at the same height: back to the start."""
    assert mission.formation is not None
    starts = load_map(WORLD).starts
    last = mission.formation[-1].positions
    home = Formation(name="home", positions={i: (*starts[i], last[i][2]) for i in mission.ids})
    back = [*reversed(mission.formation[:-1]), home]
    return mission.model_copy(update={"name": f"{mission.name}-return", "formation": back})


class Bench:
    def __init__(self, stack: Stack, mission: Mission):
        self.mission = mission
        self.back = return_mission(mission)
        self.missions = 0  # flown by the service so far (its status's `run`)
        self.ids = mission.ids
        self.names = [s.name for s in plan_of(mission)]
        endpoint = stack.router()
        self.session = open_session(endpoint)
        bases = private_bases()
        tmp = stack.procs.log_dir / "stack"
        sections: dict[str, dict[str, object]] = {
            "sim": {"map": str(WORLD)},
            "twin": {"map": str(WORLD)},
            "driver": {"map": str(WORLD)},
        }
        self.wired = Wired(
            stack.procs, endpoint, tmp, sections, list(self.ids), self.session, bases.sim, bases.driver
        )
        self.wired.start_sim("--log-level", "WARNING")
        self.wired.start_driver()
        self.wired.service("twin", "--log-level", "WARNING")
        self.wired.service("mission")
        self.status = Collector(self.session, keys.mission_status(), MissionStatus)

    def ready(self) -> None:
        for i in self.ids:
            probe = self.wired.probe(i)
            probe.wait_landed(30.0)
            wait_until(probe.link_up, 30.0, interval=0.2, what=f"drone {i}'s link up")
            wait_until(probe.fresh_pose, 30.0, interval=0.2, what=f"a fresh twin pose of drone {i}")
        wait_until(
            lambda: (s := self.status.last()) is not None and s.state != "running", 30.0, what="mission idle"
        )

    def start(self, mission: Mission) -> MissionStatus:
        """Fly `mission` to its end, every drone landed after it."""
        self.ready()
        time.sleep(1.0)  # the twin's poses settle after the previous landing
        self.missions += 1
        run = self.missions
        put_bytes(self.session, keys.mission_control(), run_payload(mission))
        end = wait_until(
            lambda: next(
                (
                    s
                    for s in self.status.snapshot()
                    if s.run == run and s.state in ("done", "aborted", "refused")
                ),
                None,
            ),
            RUN_TIMEOUT_S,
            what=f"mission {mission.name} (run {run}) to end",
        )
        for i in self.ids:
            self.wired.probe(i).wait_landed(30.0)
        return end

    def go_back(self) -> MissionStatus:
        return self.start(self.back)

    def fly(self, n: int) -> RunResult:
        t0 = time.time()
        end = self.start(self.mission)
        t1 = time.time()
        truths = {i: self.wired.probe(i).truth.snapshot() for i in self.ids}
        events = {i: self.wired.probe(i).events.snapshot() for i in self.ids}
        closest = closest_approach(truths, t0, t1)
        return RunResult(
            n,
            end.state,
            end.reason,
            round(t1 - t0, 1),
            step_skews(end.run, n, self.names, events, truths),
            closest,
            round(closest.t - t0, 1) if closest is not None else None,
            self.twin_error(),
        )

    def twin_error(self) -> float:
        worst = 0.0
        for i in self.ids:
            probe = self.wired.probe(i)
            pose, truth = probe.pose(), probe.last_truth()
            if pose is not None:
                worst = max(worst, math.dist((pose.x, pose.y, pose.z), (truth.x, truth.y, truth.z)))
        return round(worst, 3)

    def close(self) -> None:
        self.status.close()
        self.wired.close()
        self.session.close()


def _flown(bench: Bench, n: int) -> RunResult:
    result = bench.fly(n)
    print(f"run {n}: {result.state} in {result.seconds:g} s {result.reason or ''}", flush=True)
    return result


def run(runs: int, consecutive: bool) -> dict[str, object]:
    mission = load_mission(MISSION)
    separation = GuardConfig().separation_m  # the driver runs with the guard's defaults on the map
    results: list[RunResult] = []
    returns: list[dict[str, object]] = []  # return missions that did not complete (the bench stops there)
    if consecutive:
        with Stack("formation") as stack:
            bench = Bench(stack, mission)
            try:
                for n in range(1, runs + 1):
                    if n > 1:
                        back = bench.go_back()
                        if back.state != "done":
                            returns.append({"before_run": n, "state": back.state, "reason": back.reason})
                            print(f"return mission before run {n}: {back.state}: {back.reason}", flush=True)
                            break
                    results.append(_flown(bench, n))
                    if results[-1].state != "done":
                        break
            finally:
                bench.close()
            stack.check_alive()
    else:
        for n in range(1, runs + 1):
            with Stack("formation") as stack:
                bench = Bench(stack, mission)
                try:
                    results.append(_flown(bench, n))  # a stopped run is reported; the next one starts afresh
                finally:
                    bench.close()
                stack.check_alive()
    skews = [s for r in results for s in r.skews]
    closest = [r.closest for r in results if r.closest is not None]
    worst = min(closest, key=lambda c: c.distance) if closest else None
    arrival = measurement.percentiles([s.arrival_ms for s in skews])  # NaN when no step was timed
    sent = measurement.percentiles([s.sent_ms for s in skews])
    return {
        "mission": str(MISSION.relative_to(ROOT)),
        "map": str(WORLD.relative_to(ROOT)),
        "drones": len(mission.ids),
        "runs": runs,
        "consecutive": consecutive,
        "flown": len(results),
        "completed": sum(r.state == "done" for r in results),
        "return_failures": returns,
        "failures": [
            {"run": r.run, "state": r.state, "reason": r.reason} for r in results if r.state != "done"
        ],
        "seconds_per_run": [r.seconds for r in results],
        "per_run": [
            {
                "run": r.run,
                "min_separation_m": r.closest.distance if r.closest else None,
                "pair": list(r.closest.pair) if r.closest else None,
                "after_s": r.closest_after_s,
                "twin_error_after_m": r.twin_error_m,
            }
            for r in results
        ],
        "steps": [s.__dict__ for s in skews],
        "skew_arrival_ms": arrival,
        "skew_sent_ms": sent,
        "skew_goal_ms": SKEW_GOAL_MS,
        "skew_goal_met": bool(skews) and arrival["p99"] <= SKEW_GOAL_MS,
        "separation_m": separation,
        "min_separation_m": worst.distance if worst else None,
        "min_separation_pair": list(worst.pair) if worst else None,
        "separation_goal_met": worst is not None and worst.distance >= separation,
    }


def report(result: dict[str, object]) -> None:
    steps: list[dict[str, object]] = result["steps"]  # type: ignore[assignment]
    rows = [[s["run"], s["name"], s["drones"], s["arrival_ms"], s["sent_ms"]] for s in steps]
    reporting.print_table(
        "skew between drones per step (ms)",
        ["run", "step", "drones", "at the drones", "driver sends"],
        rows,
        2,
    )
    arrival: dict[str, float] = result["skew_arrival_ms"]  # type: ignore[assignment]
    print(
        f"\nskew at the drones p50 {arrival.get('p50')} ms, p99 {arrival.get('p99')} ms "
        f"(goal <= {SKEW_GOAL_MS:g} ms: {'met' if result['skew_goal_met'] else 'NOT met'})"
    )
    print(
        f"min separation {result['min_separation_m']} m between drones {result['min_separation_pair']} "
        f"(guard separation {result['separation_m']} m: {'met' if result['separation_goal_met'] else 'NOT met'})"
    )
    per_run: list[dict[str, object]] = result["per_run"]  # type: ignore[assignment]
    reporting.print_table(
        "per run",
        ["run", "min separation m", "pair", "after s", "twin error after m"],
        [
            [r["run"], r["min_separation_m"], r["pair"], r["after_s"], r["twin_error_after_m"]]
            for r in per_run
        ],
    )
    print(
        f"completed {result['completed']} of {result['runs']} runs; failures: {result['failures']}; "
        f"return missions that failed: {result['return_failures']}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="missions flown one after another (default 3)")
    parser.add_argument("--quick", action="store_true", help="one run")
    parser.add_argument(
        "--consecutive",
        action="store_true",
        help="one stack for every run, a return mission between runs (the twins' drift adds up)",
    )
    args = parser.parse_args(argv)
    result = run(1 if args.quick else args.runs, args.consecutive)
    report(result)
    path = reporting.write_result("formation_consecutive" if args.consecutive else "formation", result)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
