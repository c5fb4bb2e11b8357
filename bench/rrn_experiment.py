"""Record-and-repeat in the sim: the thesis's experiment 2 (section 7.2) on Table 7.1's L, open and closed loop.

The route is Table 7.1's 14 commands (tests/twin/routes.py THESIS_L), flown
the way the thesis's pilot flew it: each Move key starts a motion at 0.5 m/s
(`rc` with 50 on one stick, what teleop's stick mode sends) that lasts until
the next Stop (`stop`), a 1.5 s pause after Takeoff and each Stop. rrn's own
RouteRecorder records it once with its timestamps, in the sim without noise; rrn's
Repeater then flies it --repeats times per mode with the sim's seeded noise
and slow drift (seed = --seed + repeat number, so both modes meet the same
drift). Open loop replays each command the recorded time gap after the last
(section 6.4); closed loop is the project's own (it steers back to each
recorded pose). Everything runs in-process on a simulated clock: the sim's
pure model (physics 50 Hz, state 10 Hz), the twin fed every state frame, and
the Repeater's commands straight to the sim (no driver, no Zenoh).

Figures:
- deviation per command, equation 7.1: the mean over the repeats of the 2D
  distance between the position when the command is executed (at rrn's check
  before sending it) and the position recorded with it; the twin's position
  (what the thesis measured, its agent's) and the sim's truth (against the
  truth at the same command of the recording), flown with no abort (radius
  5 m, the widest rrn takes), printed beside Table 7.1's m_s;
- for radii 0.3 / 0.4 / 0.5 m, the command (1-14, as in Table 7.1) at which
  each repeat aborted (rrn's check of the twin's deviation, 3D), beside
  section 7.2.2's counts.

Calibration: the sim's slow drift (SLOW_DRIFT_MPS) is the one figure fitted,
on one number only: the open loop's mean twin deviation at command 14 in
dm/s, to Table 7.1's 0.5235 m. The per-command shape and the aborts per
radius are then the model's prediction, not fitted.

It runs twice: with the state's velocities in dm/s (the sim's default, as
real Tellos report them) and in cm/s (sim and twin configured so; --no-cm
skips it), and a third time (--no-pads skips it) by a Tello EDU with
detection on (`mon` before the recording and each repeat) over eight
mission pads laid under the L (L_PADS), whose fixes the twin fuses: rrn's
closed loop then steers against the fused pose.

Issue 15's goal for the pads run: the closed loop's final mean deviation
(the sim's truth, eq. 7.1 at command 14, Land) <= 0.03 m with 10/10 repeats
complete at r = 0.3 m, beside the same runs without pads and open loop
(`goal` in the results).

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
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypedDict

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.models import Command, SimTruth, StateFrame  # noqa: E402
from common.pads import Pad, PadLayout  # noqa: E402
from services.rrn.drone import fix_of  # noqa: E402
from services.rrn.recorder import RouteRecorder  # noqa: E402
from services.rrn.repeat import Mode, Outcome, Repeater, Settings  # noqa: E402
from services.rrn.route import Pose4, Route, RouteWriter, load_route  # noqa: E402
from services.sim.config import SimConfig  # noqa: E402
from services.sim.physics import PhysicsParams  # noqa: E402
from services.sim.sensors import VelocityUnit  # noqa: E402
from services.sim.world import World  # noqa: E402
from services.twin.config import TwinConfig  # noqa: E402
from services.twin.twin import DroneTwin  # noqa: E402
from tests.twin.routes import THESIS_L, Cmd, Hold  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
TABLE_7_1 = (
    ("Takeoff", 0.0),
    ("MoveForward", 0.102),
    ("Stop", 0.2785),
    ("MoveRight", 0.2585),
    ("Stop", 0.3170),
    ("MoveBackward", 0.3026),
    ("Stop", 0.2799),
    ("MoveRight", 0.3797),
    ("Stop", 0.4329),
    ("MoveBackward", 0.4372),
    ("Stop", 0.4925),
    ("MoveLeft", 0.5076),
    ("Stop", 0.5308),
    ("Land", 0.5235),
)
# Section 7.2.2, the first ten runs per radius (Figures 7.8-7.10), in its words.
THESIS_ABORTS = {
    "0.3": "half of the runs pass command 3 (Stop); those that do mostly finish",
    "0.4": "one third complete; two thirds abort before command 8",
    "0.5": "6 of 10 complete; the others end at commands 7 and 10; none after command 11",
}
RADII = (0.3, 0.4, 0.5)
# Eight pads under the L (the SDK knows m1-m8): on its corners and halfway along its long legs, x forward,
# y left (its right legs are -y). The recording and every repeat of the pad run fly over the same ones.
L_PADS = PadLayout(
    layout=tuple(
        Pad(id=f"m{k + 1}", x=x, y=y)
        for k, (x, y) in enumerate(
            (
                (0.0, 0.0),
                (0.9, 0.0),
                (1.8, 0.0),
                (1.8, -0.5),
                (1.2, -0.5),
                (0.6, -0.5),
                (0.6, -1.0),
                (0.0, -1.0),
            )
        )
    )
)
GOAL_FINAL_M = 0.03  # issue 15: final mean deviation (truth, eq. 7.1 at Land) of the closed loop with pads
GOAL_RADIUS_M = 0.3  # ... with every repeat complete at this validation radius
NO_ABORT = 5.0  # m: the widest radius rrn accepts, beyond anything the 2 m x 3 m route can reach
# The sim's slow drift (Ornstein-Uhlenbeck, 1-sigma m/s per axis): fitted so that the open loop's mean twin
# deviation at command 14 (dm/s) is Table 7.1's 0.52 m (seed 7, 10 repeats: 0.522 m); nothing else is fitted.
SLOW_DRIFT_MPS = 0.033
PHYSICS_DT = 0.02
STATE_EVERY = 5  # physics steps per state frame: 10 Hz
TICK_EVERY = 2  # physics steps per repeater tick: 25 Hz
T0 = 1_800_000_000.0
ADDR = ("127.0.0.1", 9000)


class Stack:
    """The sim's model and a twin on one simulated clock; commands go to the sim as the driver would send them."""

    def __init__(self, sim: SimConfig, pads: PadLayout | None = None):
        self.now = T0
        self.world = World(
            ["1"], sim.model_copy(update={"mission_pad": pads is not None}).world_params(pads), self.now
        )
        self.twin = DroneTwin(
            "1",
            TwinConfig(velocity_unit=sim.velocity_unit),
            None,
            wall=lambda: self.now,
            mono=lambda: self.now,
            pads=pads or PadLayout(layout=()),
        )
        self.ticks = 0
        self.seq = 0
        self.replies: list[str] = []
        self.world.handle(0, "command", ADDR, self.now)  # SDK mode first, as the driver's link does

    def step(self) -> None:
        self.now += PHYSICS_DT
        self.ticks += 1
        self.replies += [r.text for _, r in self.world.step(self.now)]
        if self.ticks % STATE_EVERY == 0:
            self.seq += 1
            data = self.world.datagram(self.world.states()[0])
            self.twin.on_frame(StateFrame.from_datagram("1", self.seq, self.now + 0.002, data))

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


def dist2(a: SimTruth | Pose4, b: SimTruth | Pose4) -> float:
    """Equation 7.1's distance: horizontal only."""
    return math.hypot(a.x - b.x, a.y - b.y)


@dataclass
class Recording:
    route: Route
    truths: list[SimTruth]  # truth at each command


def record(path: Path, unit: VelocityUnit, pads: PadLayout | None = None) -> Recording:
    """The pilot flies Table 7.1's L without noise; rrn's RouteRecorder writes each command with its time and pose."""
    stack = Stack(SimConfig(seed=0, noise=False, velocity_unit=unit), pads)
    stack.run(1.0)
    if pads is not None:
        stack.send(Command.from_text("mon"))
        stack.run(1.0)
    path.unlink(missing_ok=True)
    start = stack.twin.pose()
    writer = RouteWriter(path, "1", stack.now, "ground", Pose4(start.x, start.y, start.z, start.yaw))
    recorder = RouteRecorder("1", path.stem, writer, stack.now, "ground")
    truths: list[SimTruth] = []
    for step in THESIS_L:
        command = Command.from_text(step.text, source="pilot")
        recorder.on_accepted(stack.now, command, stack.pose4())
        truths.append(stack.truth())
        stack.replies.clear()
        stack.send(command)
        if isinstance(step, Hold):
            stack.run(step.seconds)
            continue
        assert isinstance(step, Cmd)
        deadline = stack.now + 30.0
        while not stack.replies:
            if stack.now > deadline:
                raise RuntimeError(f"recording: no answer to {step.text!r}")
            stack.step()
        if stack.replies[0] != "ok":
            raise RuntimeError(f"recording: {step.text!r} answered {stack.replies[0]!r}")
        stack.run(step.pause)
    stack.run(1.0)
    recorder.stop(stack.now, stack.pose4())
    return Recording(load_route(path), truths)


@dataclass
class Run:
    state: str
    reason: str | None
    aborted_at: int | None  # the command (1-14) whose check failed
    deviations: list[float | None]  # eq. 7.1, the twin's position vs the recorded one, at each command
    truth_deviations: list[float | None]  # eq. 7.1, truth vs the recording's truth
    seconds: float


def repeat(
    rec: Recording,
    mode: Mode,
    radius: float,
    seed: int,
    drift: float,
    unit: VelocityUnit,
    pads: PadLayout | None = None,
) -> Run:
    stack = Stack(SimConfig(seed=seed, slow_drift_mps=drift, velocity_unit=unit), pads)
    stack.run(1.0)
    if pads is not None:
        stack.send(
            Command.from_text("mon")
        )  # detection on before the repeat, as the pilot did when recording
        stack.run(1.0)
    rep = Repeater(rec.route, mode, Settings(validation_radius=radius), f"bench-{seed}")
    n = len(rec.route.steps)
    twin_dev: list[float | None] = [None] * n
    truth_dev: list[float | None] = [None] * n
    waiting: dict[str | int, Command] = {}

    def issue(commands: list[Command]) -> None:
        for c in commands:
            stack.replies.clear()
            stack.send(c)
            if c.answered:
                waiting[c.token] = c  # type: ignore[index]

    def note_checks() -> None:
        for i, d in enumerate(rep.deviations):
            if d is not None and twin_dev[i] is None:
                twin_dev[i] = dist2(stack.pose4(), rec.route.steps[i].pose)
                truth_dev[i] = dist2(stack.truth(), rec.truths[i])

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
    aborted_at = rep.step + 1 if rep.state == "aborted" else None
    return Run(rep.state, rep.reason, aborted_at, twin_dev, truth_dev, stack.now - started)


def mean_per_command(runs: list[Run], truth: bool = False) -> list[float | None]:
    out: list[float | None] = []
    for i in range(len(TABLE_7_1)):
        kept = [v for r in runs if (v := (r.truth_deviations if truth else r.deviations)[i]) is not None]
        out.append(round(statistics.fmean(kept), 3) if kept else None)
    return out


@dataclass
class ModeResult:
    measured: list[Run]
    completed: dict[str, int] = field(default_factory=dict)
    aborted_at: dict[str, list[int | None]] = field(
        default_factory=dict
    )  # per run: command, None = completed
    aborts: dict[str, list[str | None]] = field(default_factory=dict)

    def final_deviation(self) -> float | None:
        """Issue 15's figure: the mean truth deviation (eq. 7.1) at the last command, Land, over the repeats."""
        return mean_per_command(self.measured, truth=True)[-1]

    def summary(self) -> dict[str, object]:
        return {
            "repeats": len(self.measured),
            "final_deviation_m": self.final_deviation(),
            # Truth, as before (bench/run_all.py's goal reads it); the twin's is what the thesis measured.
            "mean_deviation_per_command": mean_per_command(self.measured, truth=True),
            "mean_twin_deviation_per_command": mean_per_command(self.measured),
            "max_twin_deviation_per_command": [
                round(max(r.deviations[i] or 0.0 for r in self.measured), 3) for i in range(len(TABLE_7_1))
            ],
            "completed": self.completed,
            "aborted_at_command": self.aborted_at,
            "mean_repeat_seconds": round(statistics.fmean(r.seconds for r in self.measured), 1),
            "abort_reasons": self.aborts,
        }


def experiment(
    repeats: int, seed: int, drift: float, unit: VelocityUnit, route_path: Path, pads: PadLayout | None = None
) -> tuple[Recording, dict[Mode, ModeResult]]:
    rec = record(route_path, unit, pads)
    out: dict[Mode, ModeResult] = {}
    for mode in ("open", "closed"):
        result = ModeResult(
            [repeat(rec, mode, NO_ABORT, seed + k, drift, unit, pads) for k in range(repeats)]
        )
        for r in RADII:
            key = f"{r:.1f}"
            runs = [repeat(rec, mode, r, seed + k, drift, unit, pads) for k in range(repeats)]
            result.completed[key] = sum(run.state == "done" for run in runs)
            result.aborted_at[key] = [run.aborted_at for run in runs]
            result.aborts[key] = [run.reason for run in runs if run.state != "done"]
        out[mode] = result
    return rec, out


class PadsGoal(TypedDict):
    goal_final_deviation_m: float
    goal_radius_m: float
    repeats: int
    pads_closed_final_deviation_m: float | None
    pads_closed_completed: int
    no_pads_closed_final_deviation_m: float | None
    no_pads_closed_completed: int
    open_final_deviation_m: float | None
    open_completed: int
    met: bool


def pads_goal(no_pads: dict[Mode, ModeResult], pads: dict[Mode, ModeResult], repeats: int) -> PadsGoal:
    """Issue 15: closed loop with pads, final mean deviation <= 3 cm and every repeat complete at r = 0.3 m,
    beside the same runs without pads (closed) and open loop (without pads, the thesis's method)."""
    key = f"{GOAL_RADIUS_M:.1f}"
    final = pads["closed"].final_deviation()
    done = pads["closed"].completed[key]
    return {
        "goal_final_deviation_m": GOAL_FINAL_M,
        "goal_radius_m": GOAL_RADIUS_M,
        "repeats": repeats,
        "pads_closed_final_deviation_m": final,
        "pads_closed_completed": done,
        "no_pads_closed_final_deviation_m": no_pads["closed"].final_deviation(),
        "no_pads_closed_completed": no_pads["closed"].completed[key],
        "open_final_deviation_m": no_pads["open"].final_deviation(),
        "open_completed": no_pads["open"].completed[key],
        "met": final is not None and final <= GOAL_FINAL_M and done == repeats,
    }


def goal_line(g: PadsGoal) -> str:
    return (
        f"goal (closed loop with pads: final mean deviation <= {g['goal_final_deviation_m']} m, "
        f"{g['repeats']}/{g['repeats']} complete at r = {g['goal_radius_m']} m): "
        f"pads closed {_fmt(g['pads_closed_final_deviation_m'])} m, {g['pads_closed_completed']}/{g['repeats']}; "
        f"no pads closed {_fmt(g['no_pads_closed_final_deviation_m'])} m, {g['no_pads_closed_completed']}/{g['repeats']}; "
        f"open {_fmt(g['open_final_deviation_m'])} m, {g['open_completed']}/{g['repeats']}: "
        f"{'met' if g['met'] else 'NOT met'}"
    )


def table(results: dict[Mode, ModeResult]) -> str:
    lines = [
        "deviation per command, eq. 7.1 (m): mean over the repeats, 2D, twin (as the thesis measured) and sim truth",
        f"{'#':>2} {'command':<13} {'Table 7.1':>9} {'open twin':>10} {'open truth':>11} "
        f"{'closed twin':>12} {'closed truth':>13}",
    ]
    cols = [
        mean_per_command(results["open"].measured),
        mean_per_command(results["open"].measured, truth=True),
        mean_per_command(results["closed"].measured),
        mean_per_command(results["closed"].measured, truth=True),
    ]
    for i, (name, thesis) in enumerate(TABLE_7_1):
        ours = [_fmt(c[i]) for c in cols]
        lines.append(
            f"{i + 1:>2} {name:<13} {thesis:>9.4f} {ours[0]:>10} {ours[1]:>11} {ours[2]:>12} {ours[3]:>13}"
        )
    lines.append("command at which each repeat aborted (- = completed), per validation radius:")
    for r in RADII:
        key = f"{r:.1f}"
        for mode in ("open", "closed"):
            at = results[mode].aborted_at[key]
            lines.append(
                f"   r = {key} m, {mode:<6}: {' '.join('-' if a is None else str(a) for a in at)}"
                f"  ({results[mode].completed[key]}/{len(at)} completed)"
            )
        lines.append(f"   r = {key} m, thesis: {THESIS_ABORTS[key]}")
    return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


MODE_COLOURS: tuple[tuple[Mode, str], ...] = (("open", "tab:red"), ("closed", "tab:blue"))


def _gaps(values: Sequence[float | None]) -> list[float]:
    """`values` with each missing one as NaN, which a plot leaves as a gap."""
    return [v if v is not None else float("nan") for v in values]


def plot(
    results: dict[Mode, ModeResult],
    path: Path,
    cm: dict[Mode, ModeResult] | None = None,
    pads: dict[Mode, ModeResult] | None = None,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bars) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [3, 2]})
    xs = list(range(1, len(TABLE_7_1) + 1))
    ax.plot(xs, [m for _, m in TABLE_7_1], color="black", marker="s", lw=2, label="Table 7.1 (real Tello)")
    for mode, colour in MODE_COLOURS:
        runs = results[mode].measured
        for r in runs:
            ax.plot(xs, _gaps(r.deviations), color=colour, alpha=0.15)
        means = mean_per_command(runs)
        ax.plot(
            xs,
            _gaps(means),
            color=colour,
            marker="o",
            lw=2,
            label=f"sim, {mode} loop (mean of {len(runs)})",
        )
    if cm is not None:
        for mode, colour in MODE_COLOURS:
            means = mean_per_command(cm[mode].measured)
            ax.plot(
                xs,
                _gaps(means),
                color=colour,
                ls="--",
                lw=1.5,
                label=f"sim, {mode} loop, velocities in cm/s",
            )
    if pads is not None:
        for mode, colour in MODE_COLOURS:
            means = mean_per_command(pads[mode].measured, truth=True)
            ax.plot(
                xs,
                _gaps(means),
                color=colour,
                ls=":",
                marker="^",
                lw=1.5,
                label=f"sim, {mode} loop, pads under the L (truth)",
            )
    for radius in RADII:
        ax.axhline(radius, color="grey", ls=":", lw=1)
    ax.set_xticks(xs, [f"{i}\n{name}" for i, (name, _) in enumerate(TABLE_7_1, 1)], fontsize=6)
    ax.set_ylabel("deviation, eq. 7.1 (m, twin, 2D)")
    ax.set_title("Table 7.1's L repeated: deviation at each command")
    ax.legend(fontsize=7)
    width = 0.27
    for k, radius in enumerate(RADII):
        key = f"{radius:.1f}"
        at = results["open"].aborted_at[key]
        counts = [sum(a == c for a in at) for c in xs] + [sum(a is None for a in at)]
        bars.bar([x + (k - 1) * width for x in [*xs, 15]], counts, width, label=f"r = {key} m")
    bars.set_xticks([*xs, 15], [*map(str, xs), "done"], fontsize=7)
    bars.set_xlabel("command at which the open-loop repeat aborted")
    bars.set_ylabel("repeats")
    bars.set_title("open loop, dm/s: where repeats ended (Fig. 7.8-7.10)", fontsize=10)
    bars.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--drift", type=float, default=SLOW_DRIFT_MPS, help="sim slow drift, 1-sigma m/s")
    parser.add_argument("--no-cm", action="store_true", help="skip the second run with velocities in cm/s")
    parser.add_argument(
        "--no-pads", action="store_true", help="skip the run with mission pads under the route"
    )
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
        "commands": [step.text for step in THESIS_L],
        "table_7_1": [{"command": name, "m_s": m} for name, m in TABLE_7_1],
        "thesis_aborts": THESIS_ABORTS,
        "sim": {
            "slow_drift_mps": args.drift,
            "slow_drift_tau_s": PhysicsParams().slow_drift_tau,
            "velocity_unit": "dm/s",
            "noise": True,
        },
        "calibrated": "sim slow_drift_mps, on the open loop's mean twin deviation at command 14 (dm/s) only",
        "deviation": "eq. 7.1, 2D: twin position at each command's check vs the position recorded with it "
        "(truth: sim truth vs truth at the same command of the recording)",
        "route": "rrn_experiment_route.csv",
    }
    cm: dict[Mode, ModeResult] | None = None
    padded: dict[Mode, ModeResult] | None = None
    if not args.no_cm:
        # The same experiment with cm/s velocities: the twin then sees drifts under 0.05 m/s that dm/s rounds away.
        with tempfile.TemporaryDirectory() as tmp:
            _, cm = experiment(repeats, args.seed, args.drift, "cm/s", Path(tmp) / "route.csv")
        print("\nstate velocities in cm/s (sim and twin configured so)")
        print(table(cm))
        doc["velocity_cm_s"] = {"open_loop": cm["open"].summary(), "closed_loop": cm["closed"].summary()}
    if not args.no_pads:
        # dm/s as before, an EDU with detection on and eight pads under the L; the twin fuses their fixes.
        with tempfile.TemporaryDirectory() as tmp:
            _, padded = experiment(repeats, args.seed, args.drift, "dm/s", Path(tmp) / "route.csv", L_PADS)
        print("\nmission pads under the route (dm/s; the twin fuses each pad fix)")
        print(table(padded))
        doc["pads"] = {
            "layout": [p.model_dump() for p in L_PADS.layout],
            "open_loop": padded["open"].summary(),
            "closed_loop": padded["closed"].summary(),
        }
        goal = pads_goal(results, padded, repeats)
        doc["goal"] = goal
        print(goal_line(goal))
    doc["wall_seconds"] = round(time.monotonic() - began, 1)
    (args.out / "rrn_experiment.json").write_text(json.dumps(doc, indent=2) + "\n")
    if not args.no_plot:
        plot(results, args.out / "rrn_experiment.png", cm, padded)
    print(f"wrote {args.out / 'rrn_experiment.json'} in {doc['wall_seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
