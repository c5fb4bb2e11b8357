"""Two minutes of the chaos soak (bench/chaos_soak.py): three drones fly through combined faults, no violation.

The long run (30 min) and its figures are in docs/reliability.md; this one
proves, on every suite run, that the soak still runs end to end and that the
invariants hold under a schedule that kills and freezes every supervised
service and the controllers, cuts links, drops replies and floods bad commands.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.chaos_schedule import make_schedule
from tests.support import run_module

SECONDS = 120
SEED = 13  # its two minutes hold every kind of fault: bench/chaos_schedule.py's kinds on all targets


@pytest.mark.timeout(600)
def test_two_minutes_of_combined_faults_break_no_invariant_and_every_service_comes_back(tmp_path: Path):
    out = tmp_path / "chaos.json"
    run = run_module(
        "bench.chaos_soak",
        *("--seconds", str(SECONDS), "--seed", str(SEED), "--drones", "3", "--out", str(out)),
        timeout=540,
    )
    assert out.exists(), run.stdout[-4000:] + run.stderr[-4000:]
    result = json.loads(out.read_text())
    assert result["violations"] == 0, json.dumps(result["violation_details"], indent=1)
    assert run.returncode == 0, run.stderr[-4000:]
    scheduled = make_schedule(SEED, SECONDS, ["1", "2", "3"])
    assert result["faults_injected"] == len(scheduled) >= 15
    assert set(result["faults_by_kind"]) == {f.what for f in scheduled}
    assert {"kill:router", "kill:driver", "stop:router", "kill:controller", "flood", "sim:link_cut"} <= {
        f.what for f in scheduled
    }
    # Every fault was timed back to health (a missing one would be a `restart`/`recovery` violation).
    assert sum(r["n"] for r in result["recovery_s_by_kind"].values()) == len(scheduled)
    seen = result["observed"]
    assert seen["takeoffs"] >= 3 and seen["once_only"] >= 20  # the drones did fly, and moves were checked
    log = out.with_suffix(".log").read_text().splitlines()
    assert sum('"schedule"' in line for line in log) == len(scheduled)
