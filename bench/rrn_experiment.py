"""Record-and-repeat in the sim: the thesis's chapter 7 experiment (Table 7.1), open loop against closed loop.

The thesis's L-trajectory (takeoff, speed 50, forward 300, ccw 90,
forward 200, land; a pilot's 1 s pause after each answer) is recorded once
in the sim without drift, then repeated --repeats times per mode with the
sim's seeded slow drift (seed = --seed + repeat number, so both modes meet the
same drift). Everything runs in-process on a simulated clock: the sim's pure
model (services.sim.world.World, physics at 50 Hz, state at 10 Hz), the twin
(services.twin.twin.DroneTwin) fed every state frame, and rrn's own Recorder
and Repeater, whose commands go straight to the sim (no driver, no Zenoh).

Figures:
- deviation per command: how far the drone really is (sim truth) from where
  it was at the same command of the recording, at the moment rrn checks that
  command; mean over the repeats, flown with no abort (radius 100 m);
  `mean_twin_deviation_per_command` is the same as rrn sees it (twin pose vs
  recorded twin pose);
- completed at r: repeats that rrn finished with validation radius r (a
  real repeat with that radius: it aborts on the twin's deviation).

It runs twice: with the state's velocities in dm/s (the sim's default, as
real Tellos report them) and in cm/s (sim and twin configured so; --no-cm
skips it). dm/s rounds a slow drift (under about 0.05 m/s) mostly to zero, so
the twin, and with it the closed loop, sees only part of it.

    python bench/rrn_experiment.py [--repeats 10] [--seed 7] [--quick] [--no-plot]

Writes bench/results/rrn_experiment.json, rrn_experiment.png and the recorded
route (rrn_experiment_route.csv).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import sdk  # noqa: E402
from common.models import Command, SimTruth, StateFrame  # noqa: E402
from services.rrn.drone import fix_of  # noqa: E402
from services.rrn.recorder import Recorder  # noqa: E402
from services.rrn.repeat import Mode, Outcome, Repeater, Settings  # noqa: E402
from services.rrn.route import Pose4, Route, RouteWriter, load_route  # noqa: E402
from services.sim.config import SimConfig  # noqa: E402
from services.sim.world import World  # noqa: E402
from services.twin.config import TwinConfig  # noqa: E402
from services.twin.twin import DroneTwin  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
L_TRAJECTORY = ("takeoff", "speed 50", "forward 300", "ccw 90", "forward 200", "land")
PILOT_PAUSE_S = 1.0  # the recording pilot's pause between an answer and the next command
RADII = (0.3, 0.4, 0.5)
NO_ABORT = 100.0
# The sim's slow drift (Ornstein-Uhlenbeck, 1-sigma m/s per axis, 30 s correlation): tuned so that the
# open loop drifts about as far as the thesis measured on a real Tello (about 0.5 m at the last command).
SLOW_DRIFT_MPS = 0.04
PHYSICS_DT = 0.02
STATE_EVERY = 5  # physics steps per state frame: 10 Hz
TICK_EVERY = 2  # physics steps per repeater tick: 25 Hz
T0 = 1_800_000_000.0
ADDR = ("127.0.0.1", 9000)


class Stack:
    """The sim's model and a twin on one simulated clock; commands go to the sim as the driver would send them."""

    def __init__(self, sim: SimConfig):
        self.now = T0
        self.world = World(["1"], sim.world_params(), self.now)
        self.twin = DroneTwin(
            "1",
            TwinConfig(velocity_unit=sim.velocity_unit),
            None,
            wall=lambda: self.now,
            mono=lambda: self.now,
        )
        self.ticks = 0
        self.seq = 0
        self.replies: list[str] = []

    def step(self) -> None:
        self.now += PHYSICS_DT
        self.ticks += 1
        self.replies += [r.text for _, r in self.world.step(self.now)]
        if self.ticks % STATE_EVERY == 0:
            parsed = sdk.parse_state_text(self.world.datagram(self.world.states()[0]))
            self.seq += 1
            frame = StateFrame.model_validate(
                {
                    **{k: int(v) if k in sdk.STATE_INT_FIELDS else v for k, v in parsed.items()},
                    "id": "1",
                    "seq": self.seq,
                    "recv_time": self.now + 0.002,
                }
            )
            self.twin.on_frame(frame)

    def send(self, command: Command) -> None:
        self.twin.on_command(command)
        self.replies += [r.text for r in self.world.handle(0, command.sdk_text(), ADDR, self.now)]

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / PHYSICS_DT)):
            self.step()

    def truth(self) -> SimTruth:
        return self.world.truths(self.now)[0]

    def pose4(self) -> Pose4:
        p = self.twin.pose()
        return Pose4(p.x, p.y, p.z, p.yaw)


def dist3(a: SimTruth, b: SimTruth) -> float:
    return math.dist((a.x, a.y, a.z), (b.x, b.y, b.z))


@dataclass
class Recording:
    route: Route
    truths: list[SimTruth]  # truth at each command
    end_truth: SimTruth


def record(path: Path, unit: str) -> Recording:
    """A pilot flies the L without drift; rrn's Recorder writes what the driver would have accepted."""
    stack = Stack(SimConfig(seed=0, noise=False, velocity_unit=unit))
    stack.run(1.0)
    path.unlink(missing_ok=True)
    start = stack.twin.pose()
    writer = RouteWriter(path, "1", stack.now, "ground", Pose4(start.x, start.y, start.z, start.yaw))
    recorder = Recorder("1", path.stem, writer, stack.now, "ground")
    truths: list[SimTruth] = []
    for text in L_TRAJECTORY:
        command = Command.from_text(text, source="pilot")
        recorder.on_accepted(stack.now, command, stack.pose4())
        truths.append(stack.truth())
        stack.replies.clear()
        stack.send(command)
        deadline = stack.now + 30.0
        while not stack.replies:
            if stack.now > deadline:
                raise RuntimeError(f"recording: no answer to {text!r}")
            stack.step()
        if stack.replies[0] != "ok":
            raise RuntimeError(f"recording: {text!r} answered {stack.replies[0]!r}")
        stack.run(PILOT_PAUSE_S)
    recorder.stop(stack.now, stack.pose4())
    return Recording(load_route(path), truths, stack.truth())


@dataclass
class Run:
    state: str
    reason: str | None
    deviations: list[float | None]  # truth, at each command's check
    twin_deviations: list[float | None]
    final_deviation: float | None  # truth, after the last command, against the recording's end
    commands_sent: int
    seconds: float


def repeat(rec: Recording, mode: Mode, radius: float, seed: int, drift: float, unit: str) -> Run:
    stack = Stack(SimConfig(seed=seed, slow_drift_mps=drift, velocity_unit=unit))
    stack.run(1.0)
    rep = Repeater(rec.route, mode, Settings(validation_radius=radius), f"bench-{seed}")
    truth_dev: list[float | None] = [None] * len(rec.route.steps)
    waiting: dict[str | int, Command] = {}

    def issue(commands: list[Command]) -> None:
        for c in commands:
            stack.replies.clear()
            stack.send(c)
            if c.answered:
                waiting[c.token] = c  # type: ignore[index]

    def note_checks() -> None:
        for i, d in enumerate(rep.deviations):
            if d is not None and truth_dev[i] is None:
                truth_dev[i] = dist3(stack.truth(), rec.truths[i])

    started = stack.now
    issue(rep.start(stack.now, fix_of(stack.twin.pose())))
    note_checks()
    while rep.state == "repeating" and stack.now - started < 180.0:
        stack.step()
        if stack.replies and waiting:
            reply = stack.replies.pop(0)
            token = next(iter(waiting))
            waiting.pop(token)
            issue(rep.on_outcome(stack.now, Outcome(token, "answered", reply)))
        if stack.ticks % TICK_EVERY == 0:
            issue(rep.tick(stack.now, fix_of(stack.twin.pose())))
        note_checks()
    final = dist3(stack.truth(), rec.end_truth) if rep.state == "done" else None
    return Run(
        rep.state, rep.reason, truth_dev, list(rep.deviations), final, len(rep.sent), stack.now - started
    )


def mean_per_command(runs: list[Run], twin: bool = False) -> list[float | None]:
    n = len(runs[0].deviations)
    out: list[float | None] = []
    for i in range(n):
        values = [(r.twin_deviations if twin else r.deviations)[i] for r in runs]
        kept = [v for v in values if v is not None]
        out.append(round(statistics.fmean(kept), 3) if kept else None)
    return out


@dataclass
class ModeResult:
    measured: list[Run]
    completed: dict[str, int] = field(default_factory=dict)
    aborts: dict[str, list[str | None]] = field(default_factory=dict)

    def summary(self) -> dict[str, object]:
        finals = [r.final_deviation for r in self.measured if r.final_deviation is not None]
        return {
            "repeats": len(self.measured),
            "mean_deviation_per_command": mean_per_command(self.measured),
            "completed": self.completed,
            "mean_twin_deviation_per_command": mean_per_command(self.measured, twin=True),
            "max_deviation_per_command": [
                round(max(r.deviations[i] or 0.0 for r in self.measured), 3) for i in range(len(L_TRAJECTORY))
            ],
            "mean_final_deviation_after_last_command": round(statistics.fmean(finals), 3) if finals else None,
            "mean_repeat_seconds": round(statistics.fmean(r.seconds for r in self.measured), 1),
            "abort_reasons": self.aborts,
        }


def experiment(
    repeats: int, seed: int, drift: float, unit: str, route_path: Path
) -> tuple[Recording, dict[Mode, ModeResult]]:
    rec = record(route_path, unit)
    out: dict[Mode, ModeResult] = {}
    for mode in ("open", "closed"):
        result = ModeResult([repeat(rec, mode, NO_ABORT, seed + k, drift, unit) for k in range(repeats)])
        for r in RADII:
            runs = [repeat(rec, mode, r, seed + k, drift, unit) for k in range(repeats)]
            result.completed[f"{r:.1f}"] = sum(run.state == "done" for run in runs)
            result.aborts[f"{r:.1f}"] = [run.reason for run in runs if run.state != "done"]
        out[mode] = result
    return rec, out


def table(results: dict[Mode, ModeResult]) -> str:
    lines = [
        "mean deviation (m, sim truth) at each command over the repeats; completed repeats per validation radius",
        f"{'#':>2} {'command':<12} {'open loop':>10} {'closed loop':>12}",
    ]
    open_dev = mean_per_command(results["open"].measured)
    closed_dev = mean_per_command(results["closed"].measured)
    for i, text in enumerate(L_TRAJECTORY):
        lines.append(f"{i:>2} {text:<12} {_fmt(open_dev[i]):>10} {_fmt(closed_dev[i]):>12}")
    for r in RADII:
        key = f"{r:.1f}"
        n = len(results["open"].measured)
        lines.append(
            f"   completed at r = {key} m: open {results['open'].completed[key]}/{n}, "
            f"closed {results['closed'].completed[key]}/{n}"
        )
    return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def plot(results: dict[Mode, ModeResult], path: Path, cm: dict[Mode, ModeResult] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    xs = list(range(len(L_TRAJECTORY)))
    for mode, colour in (("open", "tab:red"), ("closed", "tab:blue")):
        runs = results[mode].measured
        for r in runs:
            ax.plot(
                xs,
                [d if d is not None else float("nan") for d in r.deviations],
                color=colour,
                alpha=0.15,
                lw=1,
            )
        means = mean_per_command(runs)
        ax.plot(
            xs,
            [m if m is not None else float("nan") for m in means],
            color=colour,
            marker="o",
            lw=2,
            label=f"{mode} loop (mean of {len(runs)})",
        )
    if cm is not None:
        for mode, colour in (("open", "tab:red"), ("closed", "tab:blue")):
            means = mean_per_command(cm[mode].measured)
            ax.plot(
                xs,
                [m if m is not None else float("nan") for m in means],
                color=colour,
                ls="--",
                lw=1.5,
                label=f"{mode} loop, velocities in cm/s",
            )
    for r in RADII:
        ax.axhline(r, color="grey", ls=":", lw=1)
    ax.set_xticks(xs, [f"{i}\n{t}" for i, t in enumerate(L_TRAJECTORY)], fontsize=8)
    ax.set_ylabel("deviation from the recorded pose (m, truth)")
    ax.set_title("Record and repeat of the L-trajectory with drift: deviation at each command")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--drift", type=float, default=SLOW_DRIFT_MPS, help="sim slow drift, 1-sigma m/s")
    parser.add_argument("--no-cm", action="store_true", help="skip the second run with velocities in cm/s")
    parser.add_argument("--quick", action="store_true", help="3 repeats (for bench/run_all.py)")
    parser.add_argument("--no-plot", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # each abort is logged by rrn; the table says it all
    repeats = 3 if args.quick else args.repeats
    args.out.mkdir(parents=True, exist_ok=True)
    began = time.monotonic()
    _, results = experiment(repeats, args.seed, args.drift, "dm/s", args.out / "rrn_experiment_route.csv")
    print("state velocities in dm/s (the sim's default, as real Tellos report them)")
    print(table(results))
    doc: dict[str, object] = {
        "open_loop": results["open"].summary(),
        "closed_loop": results["closed"].summary(),
        "seed": args.seed,
        "commands": list(L_TRAJECTORY),
        "sim": {
            "slow_drift_mps": args.drift,
            "slow_drift_tau_s": 30.0,
            "velocity_unit": "dm/s",
            "noise": True,
        },
        "deviation": "sim truth at each command's check vs truth at the same command of the recording",
        "route": "rrn_experiment_route.csv",
    }
    cm: dict[Mode, ModeResult] | None = None
    if not args.no_cm:
        # The same experiment with cm/s velocities: the twin then sees drifts under 0.05 m/s that dm/s rounds away.
        with tempfile.TemporaryDirectory() as tmp:
            _, cm = experiment(repeats, args.seed, args.drift, "cm/s", Path(tmp) / "route.csv")
        print("\nstate velocities in cm/s (sim and twin configured so)")
        print(table(cm))
        doc["velocity_cm_s"] = {"open_loop": cm["open"].summary(), "closed_loop": cm["closed"].summary()}
    doc["wall_seconds"] = round(time.monotonic() - began, 1)
    (args.out / "rrn_experiment.json").write_text(json.dumps(doc, indent=2) + "\n")
    if not args.no_plot:
        plot(results, args.out / "rrn_experiment.png", cm)
    print(f"wrote {args.out / 'rrn_experiment.json'} in {doc['wall_seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
