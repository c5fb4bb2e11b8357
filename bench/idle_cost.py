"""Idle cost: CPU % and RSS of the whole stack (router, sim, driver, twin, rrn) with one drone hovering.

The drone takes off and hovers; this process holds a controller token (as
teleop would) so the driver's deadman does not land it, and sends nothing
else while the window runs. With --baseline REF (default main) the same
window runs on REF's code right after (bench/baseline.py), for a ratio
measured under the same load; the load average is recorded with each.

    python bench/idle_cost.py [--seconds 30] [--quick] [--baseline main]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import baseline, measurement, reporting  # noqa: E402
from bench.stack import ROOT, Stack, open_session, wait_alive  # noqa: E402
from common import keys  # noqa: E402
from common.models import SimTruth  # noqa: E402
from tests.support import Collector  # noqa: E402

GOAL_TOTAL_PERCENT = 3.0
GOAL_DRIVER_PERCENT = 1.0


def run(seconds: float = 30.0, tree: Path | None = None) -> dict[str, object]:
    """One window of the hovering stack, running `tree`'s code (None: this tree)."""
    env = baseline.code_env(tree)
    code_root = tree or ROOT
    with Stack("idle") as stack:
        endpoint = stack.router()
        with_rrn = (code_root / "services" / "rrn" / "__main__.py").exists()
        for name in ("sim", "driver", "twin", *(["rrn"] if with_rrn else [])):
            stack.start_service(name, env=env)
        with open_session(endpoint) as session:
            token = session.liveliness().declare_token(keys.alive_control("1", "bench"))
            truth = Collector(session, keys.sim_truth("1"), SimTruth)
            wait_alive(session, ["1"], "driver")
            wait_alive(session, ["1"], "twin")
            time.sleep(1.0)
            session.put(keys.cmd("1"), "takeoff")
            truth.wait_for(lambda t: t.flying and t.z > 0.7, 20.0, what="the drone hovering at ~0.8 m")
            time.sleep(1.0)
            truth.close()
            with measurement.ProcSampler(stack.pids()) as sampler:
                time.sleep(seconds)
            usage = sampler.usage()
            stack.check_alive()
            token.undeclare()
    return {
        "seconds": seconds,
        "cpu": usage.cpu_percent,
        "rss_mb": usage.rss_mb,
        "cpu_threads": usage.threads,
        "total_cpu_percent": round(sum(usage.cpu_percent.values()), 1),
        "total_rss_mb": round(sum(usage.rss_mb.values()), 1),
        "rrn": with_rrn,
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }


def report(result: dict[str, object]) -> None:
    runs = baseline.runs(result)
    cpus = {code: reporting.figures(r["cpu"]) for code, r in runs.items()}
    rsss = {code: reporting.figures(r["rss_mb"]) for code, r in runs.items()}
    names = list(dict.fromkeys(n for cpu in cpus.values() for n in cpu))
    rows: list[list[object]] = [
        [
            name,
            *(
                c
                for code in runs
                for c in (cpus[code].get(name, float("nan")), rsss[code].get(name, float("nan")))
            ),
        ]
        for name in names
    ]
    rows.append(["total", *(c for r in runs.values() for c in (r["total_cpu_percent"], r["total_rss_mb"]))])
    rows.append(["load 1m", *(c for r in runs.values() for c in (r["load_avg_1m"], ""))])
    reporting.print_table(
        f"Idle cost, 1 drone hovering, {result['seconds']} s (CPU % of one core)",
        ["process", *(h for code in runs for h in (f"cpu % {code}", f"rss MB {code}"))],
        rows,
    )
    for code, r in runs.items():
        threads = r.get("cpu_threads")
        if isinstance(threads, dict):
            print(f"  by thread, {code}: {reporting.threads_line(threads)}")
    total, driver = float(str(result["total_cpu_percent"])), cpus["this tree"].get("driver", float("nan"))
    print(
        f"  stack {total} % of a core (goal <= {GOAL_TOTAL_PERCENT:g}: {'met' if total <= GOAL_TOTAL_PERCENT else 'NOT met'}); "
        f"driver {driver} % (goal <= {GOAL_DRIVER_PERCENT:g}: {'met' if driver <= GOAL_DRIVER_PERCENT else 'NOT met'})"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--quick", action="store_true", help="10 s")
    baseline.add_flag(parser)
    args = parser.parse_args(argv)
    seconds = 10.0 if args.quick else args.seconds
    result = run(seconds)
    baseline.measure_too(result, args.baseline, lambda tree: run(seconds, tree))
    report(result)
    print(f"wrote {reporting.write_result('idle_cost', result)}")


if __name__ == "__main__":
    main()
