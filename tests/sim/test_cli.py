"""User errors on the sim's command line end in one line, not a traceback."""

from __future__ import annotations

import subprocess
import sys

from tests.support import ROOT


def run_sim(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "services.sim", *args], cwd=ROOT, capture_output=True, text=True, timeout=20
    )


def test_a_non_loopback_address_is_refused_in_one_line():
    out = run_sim("--ip", "10.1.2.3")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("error: --ip 10.1.2.3")
    assert "Traceback" not in out.stderr


def test_a_bad_config_value_names_the_field(tmp_path):
    cfg = tmp_path / "sim.toml"
    cfg.write_text('[sim]\nvelocity_unit = "mph"\n')
    out = run_sim("--config", str(cfg))
    assert out.returncode == 2 and "velocity_unit" in out.stderr and "Traceback" not in out.stderr


def test_a_missing_zenoh_config_file_is_a_one_line_error(tmp_path):
    out = run_sim("--zenoh", str(tmp_path / "nope.json5"), "--ip", "127.201.7.1")
    assert out.returncode == 2 and "--zenoh" in out.stderr and "Traceback" not in out.stderr


def test_interfaces_it_cannot_use_are_refused_in_one_line_naming_them():
    missing = run_sim("--id", "1", "2", "--interface", "lo", "nosuch0", "--ip", "127.201.8.1")
    assert missing.returncode == 2
    assert missing.stderr.strip().splitlines() == [
        "error: --interface: no network interface 'nosuch0' on this machine (see `ip link`)"
    ]
    short = run_sim("--id", "1", "2", "--interface", "lo", "--ip", "127.201.8.1")
    assert short.returncode == 2 and "1 name(s) for 2 drone(s)" in short.stderr
