"""Idle cost: CPU % and RSS of the whole stack (router, sim, driver, twin, rrn) with one drone hovering.

The drone takes off and hovers; this process holds a controller token (as
teleop would) so the driver's deadman does not land it, and sends nothing
else while the window runs.

    python bench/idle_cost.py [--seconds 30] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import measurement, reporting  # noqa: E402
from bench.stack import ROOT, Stack, open_session, private_bases, wait_alive  # noqa: E402
from common import keys  # noqa: E402
from common.models import SimTruth  # noqa: E402
from tests.support import Collector  # noqa: E402

ROOT = ROOT


def run(seconds: float = 30.0) -> dict[str, object]:
    bases = private_bases()
    with Stack("idle") as stack:
        endpoint = stack.router()
        stack.service(
            "services.sim", "--id", "1", "--ip", bases.sim, "--port", "8889", "--state-port", "8890"
        )
        stack.service(
            "services.driver",
            "--id",
            "1",
            "--drone-ip",
            bases.sim,
            "--local-ip",
            bases.driver,
            "--state-port",
            "8890",
        )
        stack.service("services.twin", "--id", "1", "--record-dir", str(stack.procs.log_dir / "rec"))
        with_rrn = (ROOT / "services" / "rrn" / "__main__.py").exists()
        if with_rrn:
            stack.service("services.rrn", "--id", "1", "--routes-dir", str(stack.procs.log_dir / "routes"))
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
        "total_cpu_percent": round(sum(usage.cpu_percent.values()), 1),
        "total_rss_mb": round(sum(usage.rss_mb.values()), 1),
        "rrn": with_rrn,
    }


def report(result: dict[str, object]) -> None:
    cpu: dict[str, float] = result["cpu"]  # type: ignore[assignment]
    rss: dict[str, float] = result["rss_mb"]  # type: ignore[assignment]
    rows = [[name, cpu[name], rss.get(name, float("nan"))] for name in cpu]
    rows.append(["total", result["total_cpu_percent"], result["total_rss_mb"]])
    reporting.print_table(
        f"Idle cost, 1 drone hovering, {result['seconds']} s (CPU % of one core)",
        ["process", "cpu %", "rss MB"],
        rows,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--quick", action="store_true", help="10 s")
    args = parser.parse_args(argv)
    result = run(10.0 if args.quick else args.seconds)
    report(result)
    print(f"wrote {reporting.write_result('idle_cost', result)}")


if __name__ == "__main__":
    main()
