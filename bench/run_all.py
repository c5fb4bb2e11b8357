"""Run every benchmark, one process each, then print every figure from their result files.

    python bench/run_all.py [--quick] [--only cmd_latency scale ...]

--quick bounds each one so the whole suite takes under 5 minutes on 2 cores.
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

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import harness  # noqa: E402

BENCH = harness.ROOT / "bench"
# In order: the in-process one first, then the ones that start stacks, the longest last.
SUITE = ["twin_accuracy", "cmd_latency", "state_latency", "idle_cost", "scale", "rrn_experiment"]
TIMEOUT_S = {"quick": 240, "full": 1800}


def run_one(name: str, quick: bool) -> tuple[bool, float]:
    script = BENCH / f"{name}.py"
    argv = [sys.executable, str(script), *(["--quick"] if quick else [])]
    print(f"\n===== {name} =====", flush=True)
    t0 = time.monotonic()
    try:
        rc = subprocess.run(argv, cwd=harness.ROOT, timeout=TIMEOUT_S["quick" if quick else "full"]).returncode
    except subprocess.TimeoutExpired:
        print(f"{name}: timed out", flush=True)
        rc = -1
    took = time.monotonic() - t0
    print(f"----- {name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {took:.0f} s", flush=True)
    return rc == 0, took


def load(name: str) -> dict[str, object] | None:
    path = harness.RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def summary() -> list[tuple[str, str]]:
    """(figure, value) for every headline figure in the result files."""
    out: list[tuple[str, str]] = []
    if (r := load("cmd_latency")):
        p, raw = r["project_ms"], r["raw_ms"]
        out += [("cmd latency p50 / p99 (ms)", f"{p['p50']} / {p['p99']}"),
                ("raw UDP p50 / p99 (ms)", f"{raw['p50']} / {raw['p99']}"),
                ("added p50 / p99 (ms, goal <= 1 / 3)", f"{r['added_p50_ms']} / {r['added_p99_ms']}")]
        if "djitellopy_ms" in r:
            d = r["djitellopy_ms"]
            out.append(("djitellopy p50 / p99 (ms)", f"{d['p50']} / {d['p99']}"))
    if (r := load("state_latency")):
        out.append(("state -> pose p50 / p99 (ms, goal p99 <= 5)", f"{r['p50_ms']} / {r['p99_ms']} (n={r['n']})"))
    if (r := load("scale")):
        for row in r["rows"]:
            lost = row["frames_sent"] - row["frames_received"]
            cpu = ", ".join(f"{k} {v:.0f}" for k, v in row["cpu"].items() if k != "bench")
            out.append((f"scale {row['drones']} drones: lost, lag p50/p99 ms, cpu %",
                        f"{lost} of {row['frames_sent']}, {row['lag_p50_ms']}/{row['lag_p99_ms']}, {cpu}"))
        out.append(("scale verdict", r["verdict"]))
    if (r := load("twin_accuracy")):
        for name, route in r["routes"].items():
            out.append((f"twin {name}: final / mean / max error (m), thesis final, state agree %",
                        f"{route['final_error_m']} / {route['mean_error_m']} / {route['max_error_m']}, "
                        f"{route['baseline_final_error_m']}, {route['flight_state_agreement']}"))
    if (r := load("idle_cost")):
        cpu = ", ".join(f"{k} {v}" for k, v in r["cpu"].items())
        out.append(("idle CPU % (1 drone hovering)", f"total {r['total_cpu_percent']} ({cpu})"))
    if (r := load("rrn_experiment")):
        for mode in ("open_loop", "closed_loop"):
            if mode in r:
                m = r[mode]
                dev = m.get("mean_deviation_per_command") or []
                out.append((f"rrn {mode}: final mean deviation (m), completed at r=0.3/0.4/0.5",
                            f"{dev[-1] if dev else '?'}, {'/'.join(str(m['completed'].get(k)) for k in ('0.3', '0.4', '0.5'))}"))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="bounded runs: the whole suite in under 5 minutes")
    parser.add_argument("--only", nargs="+", choices=SUITE, help="run only these")
    args = parser.parse_args(argv)
    t0 = time.monotonic()
    failed, times = [], {}
    for name in args.only or SUITE:
        if not (BENCH / f"{name}.py").exists():
            print(f"\n===== {name}: not there yet, skipped =====")
            continue
        ok, times[name] = run_one(name, args.quick)
        if not ok:
            failed.append(name)
    rows = [[k, v] for k, v in summary()]
    harness.print_table("All figures (bench/results/*.json)", ["figure", "value"], rows, left=2)
    m = harness.machine()
    print(f"\nmachine: {m['cores']} cores, load average {m['load_avg_1_5_15']}; "
          f"took {time.monotonic() - t0:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in times.items())})")
    if failed:
        print(f"FAILED: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
