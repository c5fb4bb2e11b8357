"""tello-teleop as a process on a pseudo-terminal: keys typed in, commands out, tokens gone when killed."""

from __future__ import annotations

import signal

import pytest
import zenoh

from common import keys
from common.liveliness import alive_keys
from common.models import Command
from tests.support import Collector, run_module, wait_until
from tests.teleop.harness import PtyTeleop


def control_tokens(session: zenoh.Session, drone_id: str) -> set[str]:
    return alive_keys(session, keys.alive_control_all(drone_id), timeout=2.0)


@pytest.mark.timeout(40)
def test_typed_keys_fly_and_sigkill_drops_the_controller_token(
    procs, router: str, zsession: zenoh.Session, tmp_path
):
    got = Collector(zsession, keys.cmd("1"), Command)
    tp = PtyTeleop(procs, "--id", "1", "--zenoh", router, "--log-dir", str(tmp_path / "logs"))
    wait_until(
        lambda: control_tokens(zsession, "1") == {keys.alive_control("1", "teleop")},
        15.0,
        what="controller token",
    )
    wait_until(lambda: "router up" in tp.output(), 10.0, what="cockpit drawn")
    tp.type("t")
    got.wait_for(lambda c: c.cmd == "takeoff", 5.0, "takeoff")
    tp.popen.send_signal(signal.SIGKILL)
    tp.popen.wait(5)
    wait_until(lambda: control_tokens(zsession, "1") == set(), 5.0, what="controller token gone")
    logs = list((tmp_path / "logs").glob("teleop-*.csv"))
    assert len(logs) == 1 and ",takeoff," in logs[0].read_text()


@pytest.mark.timeout(40)
def test_ctrl_c_on_the_ground_quits_cleanly(procs, router: str, zsession: zenoh.Session, tmp_path):
    tp = PtyTeleop(procs, "--id", "1", "--zenoh", router, "--log-dir", str(tmp_path))
    wait_until(lambda: control_tokens(zsession, "1"), 15.0, what="controller token")
    wait_until(lambda: "router up" in tp.output(), 10.0, what="cockpit drawn")
    tp.type(b"\x03")
    assert tp.popen.wait(10) == 0
    wait_until(lambda: control_tokens(zsession, "1") == set(), 5.0, what="controller token dropped on quit")


def test_without_a_terminal_it_says_so_in_one_line(tmp_path):
    res = run_module("services.teleop", "--log-dir", str(tmp_path))
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "error: tello-teleop needs a terminal (run it in a terminal, ssh -t or tmux)"
    ]


def test_a_bad_keymap_in_the_config_is_a_one_line_error(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[teleop.keys]\nland = ["t"]\n')
    res = run_module("services.teleop", "--config", str(cfg))
    assert res.returncode == 2
    assert res.stderr.strip() == "error: config [teleop] keys: 't' is bound to both takeoff and land"


@pytest.mark.timeout(40)
def test_sigterm_quits_cleanly_and_drops_the_tokens(procs, router: str, zsession: zenoh.Session, tmp_path):
    tp = PtyTeleop(procs, "--id", "1", "--zenoh", router, "--log-dir", str(tmp_path))
    wait_until(lambda: control_tokens(zsession, "1"), 15.0, what="controller token")
    wait_until(lambda: "router up" in tp.output(), 10.0, what="cockpit drawn")
    tp.popen.send_signal(signal.SIGTERM)
    assert tp.popen.wait(10) == 0
    wait_until(lambda: control_tokens(zsession, "1") == set(), 5.0, what="controller token dropped on quit")
