"""Run every benchmark, one process each, then print every figure from their result files.

    python bench/run_all.py [--quick] [--only cmd_latency scale ...] [--markdown]
    python bench/run_all.py --report --markdown    # the figures of the last runs, as a table

--quick bounds each one so the whole suite takes under 5 minutes on 2 cores;
without it scale also profiles the first drone count that misses its goal.
A benchmark that fails is reported and the others still run; the exit code
is 1 if any failed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import measurement, reporting  # noqa: E402
from bench.stack import ROOT  # noqa: E402

BENCH = ROOT / "bench"
# In order: the in-process one first, then the ones that start stacks, the longest last.
SUITE = ["twin_accuracy", "cmd_latency", "state_latency", "idle_cost", "scale", "rrn_experiment"]
TIMEOUT_S = {"quick": 240, "full": 1800}


def run_one(name: str, quick: bool) -> tuple[bool, float]:
    script = BENCH / f"{name}.py"
    extra = ["--profile"] if name == "scale" and not quick and measurement.py_spy() else []
    argv = [sys.executable, str(script), *(["--quick"] if quick else []), *extra]
    print(f"\n===== {name} =====", flush=True)
    t0 = time.monotonic()
    try:
        rc = subprocess.run(argv, cwd=ROOT, timeout=TIMEOUT_S["quick" if quick else "full"]).returncode
    except subprocess.TimeoutExpired:
        print(f"{name}: timed out", flush=True)
        rc = -1
    took = time.monotonic() - t0
    print(f"----- {name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {took:.0f} s", flush=True)
    return rc == 0, took


class Read(BaseModel):
    """What the report reads of a result file; the rest of the file is passed over."""

    model_config = ConfigDict(extra="ignore")


class Spread(Read):
    p50: float
    p99: float


class CmdLatency(Read):
    n: int
    project_ms: Spread
    raw_ms: Spread
    djitellopy_ms: Spread | None = None
    fast_tick_ms: float | None = None
    project_fast_tick_ms: Spread | None = None
    zenoh_relay_ms: Spread | None = None
    added_p50_ms: float
    added_p99_ms: float


class StateLatency(Read):
    n: int
    p50_ms: float
    p99_ms: float
    floor_ms: Spread | None = None  # two bare relays where the driver and the twin stand


class ScaleRow(Read):
    drones: int
    code: str = "this tree"
    truths_missing: int = 0  # frames the driver got that the sim sent no truth for: their loss is unknown
    frames_sent: int
    frames_received: int
    lag_p50_ms: float
    lag_p99_ms: float
    cpu: dict[str, float]
    rss_mb: dict[str, float]


class Scale(Read):
    rows: list[ScaleRow]


class Route(Read):
    path_m: float
    final_error_m: float
    mean_error_m: float
    max_error_m: float
    max_error_pct_of_path: float | None = None
    baseline_final_error_m: float
    flight_state_agreement: float | None = None


class TwinAccuracy(Read):
    routes: dict[str, Route]


class IdleCost(Read):
    seconds: float
    cpu: dict[str, float]
    total_cpu_percent: float


class RrnMode(Read):
    repeats: int | None = None
    mean_deviation_per_command: list[float] = []
    completed: dict[str, int] = {}


class RrnExperiment(Read):
    open_loop: RrnMode | None = None
    closed_loop: RrnMode | None = None


class Machine(Read):
    utc: str
    load_avg_1_5_15: list[float]


class LoadRow(Read):
    load_avg_1m: float | None = None


class Written(Read):
    """When a file was written: its machine record, and the load while measuring where its rows have it."""

    machine: Machine | None = None
    rows: list[LoadRow] = []


R = TypeVar("R", bound=Read)


def load(name: str, form: type[R]) -> R | None:
    path = reporting.RESULTS / f"{name}.json"
    return form.model_validate(json.loads(path.read_text())) if path.exists() else None


Row = tuple[str, str, str, str]  # figure, measured, goal, met ("yes", "NO" or "")


def _code(label: str) -> str:
    """A baseline's label once (scale.py wrote some as 'eb4d2d6 eb4d2d6')."""
    return " ".join(dict.fromkeys(label.split()))


def _met(ok: bool) -> str:
    return "yes" if ok else "NO"


def summary() -> list[Row]:
    """Every headline figure in the result files, with its goal from issue #9 where it has one."""
    out: list[Row] = []
    if c := load("cmd_latency", CmdLatency):
        p, raw = c.project_ms, c.raw_ms
        out += [
            (f"command put -> datagram p50 / p99, {c.n} rc (ms)", f"{p.p50} / {p.p99}", "", ""),
            ("raw UDP socket p50 / p99 (ms)", f"{raw.p50} / {raw.p99}", "", ""),
        ]
        if d := c.djitellopy_ms:
            out.append(("djitellopy send_rc_control p50 / p99 (ms)", f"{d.p50} / {d.p99}", "", ""))
        if f := c.project_fast_tick_ms:
            out.append(
                (
                    f"the same with the driver's tick at {c.fast_tick_ms} ms (default 10) p50 / p99 (ms)",
                    f"{f.p50} / {f.p99}",
                    "",
                    "",
                )
            )
        if z := c.zenoh_relay_ms:
            out.append(("bare Zenoh relay (floor) p50 / p99 (ms)", f"{z.p50} / {z.p99}", "", ""))
        out.append(
            (
                "command latency added over raw UDP p50 / p99 (ms)",
                f"{c.added_p50_ms} / {c.added_p99_ms}",
                "<= 1 / <= 3",
                _met(c.added_p50_ms <= 1.0 and c.added_p99_ms <= 3.0),
            )
        )
    if s := load("state_latency", StateLatency):
        out.append(
            (
                f"state datagram -> twin pose p50 / p99, {s.n} frames (ms)",
                f"{s.p50_ms} / {s.p99_ms}",
                "p99 <= 5",
                _met(s.p99_ms <= 5.0),
            )
        )
        if f := s.floor_ms:
            out.append(
                ("the same through two bare relays (floor) p50 / p99 (ms)", f"{f.p50} / {f.p99}", "", "")
            )
    if sc := load("scale", Scale):
        for row in sc.rows:
            ours = row.code == "this tree"
            known = row.truths_missing == 0
            lost = row.frames_sent - row.frames_received
            cpu = ", ".join(f"{k} {v:.0f}" for k, v in row.cpu.items() if k != "bench")
            rss = ", ".join(f"{k} {v:.0f}" for k, v in row.rss_mb.items() if k != "bench")
            goal = "0 lost, p99 <= 50" if row.drones == 200 and ours else ""
            met = _met(known and lost == 0 and row.lag_p99_ms <= 50.0) if goal else ""
            loss = (
                f"{lost} of {row.frames_sent}"
                if known
                else f"not known ({row.truths_missing} frames had no truth)"
            )
            out.append(
                (
                    f"{row.drones} drones{'' if ours else f' ({_code(row.code)})'}: lost of sent; "
                    "pose lag p50 / p99 (ms); CPU %; RSS MB",
                    f"{loss}; {row.lag_p50_ms} / {row.lag_p99_ms}; {cpu}; {rss}",
                    goal,
                    met,
                )
            )
    if t := load("twin_accuracy", TwinAccuracy):
        for name, route in t.routes.items():
            out.append(
                (
                    f"twin {name} ({route.path_m} m): final / mean / max error (m); thesis estimator final; "
                    "flight state agreement %",
                    f"{route.final_error_m} / {route.mean_error_m} / {route.max_error_m} "
                    f"({route.max_error_pct_of_path} % of path); "
                    f"{route.baseline_final_error_m}; {route.flight_state_agreement}",
                    *_twin_goal(route),
                )
            )
    if i := load("idle_cost", IdleCost):
        cpu = ", ".join(f"{k} {v}" for k, v in i.cpu.items())
        out.append(
            (
                f"idle CPU %, 1 drone hovering, {i.seconds:.0f} s",
                f"total {i.total_cpu_percent} ({cpu})",
                "",
                "",
            )
        )
    if r := load("rrn_experiment", RrnExperiment):
        for mode, m in (("open_loop", r.open_loop), ("closed_loop", r.closed_loop)):
            if m is None:
                continue
            dev = m.mean_deviation_per_command
            out.append(
                (
                    f"RRN {mode.replace('_', ' ')}, {m.repeats} repeats: final mean deviation (m); "
                    "completed at r = 0.3 / 0.4 / 0.5 m",
                    f"{dev[-1] if dev else '?'}; {' / '.join(str(m.completed.get(k)) for k in ('0.3', '0.4', '0.5'))}",
                    *(_rrn_goal(m) if mode == "closed_loop" else ("", "")),
                )
            )
    return out


def _twin_goal(route: Route) -> tuple[str, str]:
    """Issue #4's accuracy goals, for the thesis's routes: final <= 10 cm, error <= 5 % of the path, states >= 95 %."""
    if route.flight_state_agreement is None:
        return "", ""
    ok = (
        route.final_error_m <= 0.10
        and route.max_error_m <= 0.05 * route.path_m
        and route.flight_state_agreement >= 95.0
    )
    return "final <= 0.10, max <= 5 % of path, states >= 95 %", _met(ok)


def _rrn_goal(m: RrnMode) -> tuple[str, str]:
    dev = m.mean_deviation_per_command
    ok = bool(dev) and dev[-1] <= 0.10 and m.completed.get("0.3") == m.repeats
    return "final <= 0.10; all complete at 0.3", _met(ok)


def measured_when() -> str:
    """When each result file was written and the machine's 1-minute load average then."""
    parts = []
    for name in SUITE:
        w = load(name, Written)
        if w is None:
            continue
        loads = [row.load_avg_1m for row in w.rows if row.load_avg_1m is not None]
        if w.machine and loads:
            parts.append(f"{name} {w.machine.utc[11:16]} UTC load {min(loads)}-{max(loads)} while measuring")
        elif w.machine:
            parts.append(f"{name} {w.machine.utc[11:16]} UTC load {w.machine.load_avg_1_5_15[0]}")
        else:
            parts.append(f"{name} (no machine record)")
    return "; ".join(parts)


def markdown(rows: list[Row]) -> str:
    lines = [
        f"On {reporting.machine()['cores']} shared cores; written at (and 1-minute load average then): "
        f"{measured_when()}.",
        "",
        "| figure | measured | goal | met |",
        "|---|---|---|---|",
    ]
    lines += [f"| {f} | {v} | {g} | {ok} |" for f, v, g, ok in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="bounded runs: the whole suite in under 5 minutes"
    )
    parser.add_argument("--only", nargs="+", choices=SUITE, help="run only these")
    parser.add_argument(
        "--report", action="store_true", help="run nothing: print the figures of the last runs"
    )
    parser.add_argument("--markdown", action="store_true", help="print the figures as a Markdown table too")
    args = parser.parse_args(argv)
    if args.report:
        args.only = []
    t0 = time.monotonic()
    failed, times = [], {}
    for name in SUITE if args.only is None else args.only:
        if not (BENCH / f"{name}.py").exists():
            print(f"\n===== {name}: not there yet, skipped =====")
            continue
        ok, times[name] = run_one(name, args.quick)
        if not ok:
            failed.append(name)
    rows = summary()
    reporting.print_table(
        "All figures (bench/results/*.json)", ["figure", "measured", "goal", "met"], rows, left=4
    )
    if args.markdown:
        print("\n" + markdown(rows))
    m = reporting.machine()
    print(
        f"\nmachine: {m['cores']} cores, load average {m['load_avg_1_5_15']}; "
        f"took {time.monotonic() - t0:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in times.items())})"
    )
    if failed:
        print(f"FAILED: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
