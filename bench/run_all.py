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
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import harness  # noqa: E402

BENCH = harness.ROOT / "bench"
# In order: the in-process one first, then the ones that start stacks, the longest last.
SUITE = ["twin_accuracy", "cmd_latency", "state_latency", "idle_cost", "scale", "rrn_experiment"]
TIMEOUT_S = {"quick": 240, "full": 1800}


def run_one(name: str, quick: bool) -> tuple[bool, float]:
    script = BENCH / f"{name}.py"
    extra = ["--profile"] if name == "scale" and not quick and harness.py_spy() else []
    argv = [sys.executable, str(script), *(["--quick"] if quick else []), *extra]
    print(f"\n===== {name} =====", flush=True)
    t0 = time.monotonic()
    try:
        rc = subprocess.run(
            argv, cwd=harness.ROOT, timeout=TIMEOUT_S["quick" if quick else "full"]
        ).returncode
    except subprocess.TimeoutExpired:
        print(f"{name}: timed out", flush=True)
        rc = -1
    took = time.monotonic() - t0
    print(f"----- {name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {took:.0f} s", flush=True)
    return rc == 0, took


def load(name: str) -> dict[str, Any] | None:
    """A result file as json.loads gives it: each bench writes its own shape, read here by key."""
    path = harness.RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


Row = tuple[str, str, str, str]  # figure, measured, goal, met ("yes", "NO" or "")


def _met(ok: bool) -> str:
    return "yes" if ok else "NO"


def summary() -> list[Row]:
    """Every headline figure in the result files, with its goal from issue #9 where it has one."""
    out: list[Row] = []
    if r := load("cmd_latency"):
        p, raw = r["project_ms"], r["raw_ms"]
        out += [
            (f"command put -> datagram p50 / p99, {r['n']} rc (ms)", f"{p['p50']} / {p['p99']}", "", ""),
            ("raw UDP socket p50 / p99 (ms)", f"{raw['p50']} / {raw['p99']}", "", ""),
        ]
        if "djitellopy_ms" in r:
            d = r["djitellopy_ms"]
            out.append(("djitellopy send_rc_control p50 / p99 (ms)", f"{d['p50']} / {d['p99']}", "", ""))
        if "project_fast_tick_ms" in r:
            f = r["project_fast_tick_ms"]
            out.append(
                (
                    f"the same with the driver's tick at {r['fast_tick_ms']} ms (default 10) p50 / p99 (ms)",
                    f"{f['p50']} / {f['p99']}",
                    "",
                    "",
                )
            )
        if "zenoh_relay_ms" in r:
            z = r["zenoh_relay_ms"]
            out.append(("bare Zenoh relay (floor) p50 / p99 (ms)", f"{z['p50']} / {z['p99']}", "", ""))
        out.append(
            (
                "command latency added over raw UDP p50 / p99 (ms)",
                f"{r['added_p50_ms']} / {r['added_p99_ms']}",
                "<= 1 / <= 3",
                _met(r["added_p50_ms"] <= 1.0 and r["added_p99_ms"] <= 3.0),
            )
        )
    if r := load("state_latency"):
        out.append(
            (
                f"state datagram -> twin pose p50 / p99, {r['n']} frames (ms)",
                f"{r['p50_ms']} / {r['p99_ms']}",
                "p99 <= 5",
                _met(r["p99_ms"] <= 5.0),
            )
        )
    if r := load("scale"):
        for row in r["rows"]:
            lost = row["frames_sent"] - row["frames_received"]
            cpu = ", ".join(f"{k} {v:.0f}" for k, v in row["cpu"].items() if k != "bench")
            rss = ", ".join(f"{k} {v:.0f}" for k, v in row["rss_mb"].items() if k != "bench")
            goal = "0 lost, p99 <= 50" if row["drones"] == 200 else ""
            met = _met(lost == 0 and row["lag_p99_ms"] <= 50.0) if goal else ""
            out.append(
                (
                    f"{row['drones']} drones: lost of sent; pose lag p50 / p99 (ms); CPU %; RSS MB",
                    f"{lost} of {row['frames_sent']}; {row['lag_p50_ms']} / {row['lag_p99_ms']}; {cpu}; {rss}",
                    goal,
                    met,
                )
            )
    if r := load("twin_accuracy"):
        for name, route in r["routes"].items():
            pct = route.get("max_error_pct_of_path")
            out.append(
                (
                    f"twin {name} ({route['path_m']} m): final / mean / max error (m); thesis estimator final; "
                    "flight state agreement %",
                    f"{route['final_error_m']} / {route['mean_error_m']} / {route['max_error_m']} ({pct} % of path); "
                    f"{route['baseline_final_error_m']}; {route['flight_state_agreement']}",
                    *_twin_goal(name, route),
                )
            )
    if r := load("idle_cost"):
        cpu = ", ".join(f"{k} {v}" for k, v in r["cpu"].items())
        out.append(
            (
                f"idle CPU %, 1 drone hovering, {r['seconds']:.0f} s",
                f"total {r['total_cpu_percent']} ({cpu})",
                "",
                "",
            )
        )
    if r := load("rrn_experiment"):
        for mode in ("open_loop", "closed_loop"):
            m = r.get(mode)
            if not isinstance(m, dict):
                continue
            dev = m.get("mean_deviation_per_command") or []
            done = m.get("completed", {})
            out.append(
                (
                    f"RRN {mode.replace('_', ' ')}, {m.get('repeats')} repeats: final mean deviation (m); "
                    "completed at r = 0.3 / 0.4 / 0.5 m",
                    f"{dev[-1] if dev else '?'}; {' / '.join(str(done.get(k)) for k in ('0.3', '0.4', '0.5'))}",
                    *(_rrn_goal(m, dev) if mode == "closed_loop" else ("", "")),
                )
            )
    return out


def _twin_goal(name: str, route: dict[str, float]) -> tuple[str, str]:
    """Issue #4's accuracy goals, for the thesis's routes: final <= 10 cm, error <= 5 % of the path, states >= 95 %."""
    if route.get("flight_state_agreement") is None:
        return "", ""
    ok = (
        route["final_error_m"] <= 0.10
        and route["max_error_m"] <= 0.05 * route["path_m"]
        and route["flight_state_agreement"] >= 95.0
    )
    return "final <= 0.10, max <= 5 % of path, states >= 95 %", _met(ok)


def _rrn_goal(m: dict[str, object], dev: list[float]) -> tuple[str, str]:
    done: dict[str, int] = m.get("completed", {})  # type: ignore[assignment]
    ok = bool(dev) and dev[-1] <= 0.10 and done.get("0.3") == m.get("repeats")
    return "final <= 0.10; all complete at 0.3", _met(ok)


def measured_when() -> str:
    """When each result file was written and the machine's 1-minute load average then."""
    parts = []
    for name in SUITE:
        r = load(name)
        m = r.get("machine") if r else None
        loads = [row["load_avg_1m"] for row in r.get("rows", []) if "load_avg_1m" in row] if r else []
        if isinstance(m, dict) and loads:
            parts.append(f"{name} {m['utc'][11:16]} UTC load {min(loads)}-{max(loads)} while measuring")
        elif isinstance(m, dict):
            parts.append(f"{name} {m['utc'][11:16]} UTC load {m['load_avg_1_5_15'][0]}")
        elif r is not None:
            parts.append(f"{name} (no machine record)")
    return "; ".join(parts)


def markdown(rows: list[Row]) -> str:
    lines = [
        f"On {harness.machine()['cores']} shared cores; written at (and 1-minute load average then): "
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
    harness.print_table(
        "All figures (bench/results/*.json)", ["figure", "measured", "goal", "met"], rows, left=4
    )
    if args.markdown:
        print("\n" + markdown(rows))
    m = harness.machine()
    print(
        f"\nmachine: {m['cores']} cores, load average {m['load_avg_1_5_15']}; "
        f"took {time.monotonic() - t0:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in times.items())})"
    )
    if failed:
        print(f"FAILED: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
