"""The driver flying the simulated Tello through a real Zenoh router."""

from __future__ import annotations

import math
import signal
import subprocess
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from common import keys
from common.models import SimFaults
from tests.support import (
    BLOCK,
    ROOT,
    Processes,
    Stack,
    client_config,
    free_tcp_port,
    start_router,
    wait_until,
)

ZENOH_CLI = ROOT / ".venv" / "bin" / "zenoh"


@pytest.mark.timeout(60)
def test_text_commands_fly_the_sim_and_sigterm_lands_first(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    stack.start_sim()
    driver = stack.start_driver()

    cli = subprocess.run(
        [
            str(ZENOH_CLI),
            "--mode",
            "client",
            "--connect",
            router,
            "--cfg",
            "scouting/multicast/enabled:false",
            "put",
            "-k",
            keys.cmd("1"),
            "-v",
            "takeoff",
        ],
        capture_output=True,
        timeout=20,
        cwd=ROOT,
    )
    assert cli.returncode == 0, cli.stderr.decode()
    wait_until(lambda: (t := stack.truth["1"].last()) and t.flying and t.z > 0.7, 10.0, what="sim in the air")
    wait_until(
        lambda: stack.has_event("1", type="answered", cmd="takeoff", reply="ok"), 5.0, what="takeoff ok"
    )

    x0 = stack.truth["1"].last().x
    stack.put("forward 50")
    stack.wait_event("1", 10.0, "forward answered", type="answered", cmd="forward 50", reply="ok")
    assert stack.probe().truth_now().x - x0 == pytest.approx(0.5, abs=0.1)
    status = stack.status()
    assert status is not None and status.flying and status.link == "up" and status.last_cmd == "forward 50"
    replies = list(zsession.get(keys.driver_status("1") + "?format=msgpack", timeout=3.0))
    packed = msgpack.unpackb(replies[0].ok.payload.to_bytes())
    assert str(replies[0].ok.encoding).startswith("application/msgpack") and packed["link"] == "up"

    driver.signal(signal.SIGTERM)
    stack.wait_landed(timeout=10.0)
    driver.popen.wait(10.0)
    assert driver.popen.returncode == 0
    assert "driver stopped" in driver.log()


@pytest.mark.timeout(60)
def test_dropped_replies_three_tries_then_land_and_link_lost(
    procs: Processes, router: str, zsession: zenoh.Session, tmp_path: Path
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    stack.start_sim()
    stack.start_driver(config={"timeout_short_s": 0.5})
    stack.take_off()

    stack.fault_applied(SimFaults(drop_replies=1.0))
    zsession.put(keys.cmd("1"), b'{"cmd": "battery?", "token": "b1"}')
    stack.wait_event("1", 6.0, "link lost", type="link", state="lost", reason="link_lost")
    sent = [e for e in stack.events["1"].snapshot() if e.token == "b1" and e.type == "sent"]
    assert [e.attempt for e in sent] == [1, 2, 3]
    assert stack.has_event("1", type="failed", token="b1", reason="no answer after 3 tries")
    # Put in the same tick as the link event, after it: it may still be on its way.
    stack.wait_event("1", 5.0, "fail-safe landing", type="failsafe", action="land", reason="link_lost")
    stack.wait_landed(timeout=10.0)
    status = stack.status()
    assert status is not None and status.link == "lost" and status.failed >= 1 and status.retried >= 2
    assert stack.put("takeoff") is None
    stack.wait_event("1", 3.0, "takeoff refused", type="rejected", cmd="takeoff", reason="link lost")

    stack.fault(SimFaults(clear=True))
    wait_until(lambda: (s := stack.status()) and s.link == "up", 5.0, what="link up again")


@pytest.mark.timeout(60)
def test_dropped_replies_a_move_flies_once_then_probes_then_land_and_link_lost(
    procs: Processes, router: str, zsession: zenoh.Session, tmp_path: Path
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    stack.start_sim()
    # forward 50 is awaited 1 s + 50 cm at 50 cm/s; the sim flies it at 1 m/s
    stack.start_driver(config={"timeout_short_s": 0.5, "timeout_move_s": 1.0})
    stack.take_off()
    before = stack.truth["1"].last()
    assert before is not None

    stack.fault_applied(SimFaults(drop_replies=1.0))
    t0 = time.time()
    zsession.put(keys.cmd("1"), b'{"cmd": "forward", "args": [50], "token": "f1"}', congestion_control=BLOCK)
    stack.wait_event("1", 8.0, "link lost", type="link", state="lost", reason="link_lost")
    stack.wait_event("1", 3.0, "the first fail-safe land", type="sent", cmd="land")
    sent = [e for e in stack.events["1"].snapshot() if e.type == "sent" and e.t >= t0]
    assert [(e.cmd, e.attempt) for e in sent[:5]] == [
        ("forward 50", 1),
        ("battery?", 1),
        ("battery?", 2),
        ("battery?", 3),
        ("land", 1),
    ]
    assert stack.has_event(
        "1",
        type="failed",
        token="f1",
        reason="no answer within 2.0 s; not repeated, outcome unknown (the link is lost)",
    )
    assert stack.has_event("1", type="failsafe", action="land", reason="link_lost")
    stack.wait_landed(timeout=10.0)
    after = stack.truth["1"].last()
    assert after is not None
    flown = math.hypot(after.x - before.x, after.y - before.y)
    assert 0.4 < flown < 0.6, flown  # 50 cm once; a repeat would have flown 1 m or more
    assert not [e for e in stack.events["1"].snapshot() if e.cmd == "forward 50" and e.type == "retried"]


@pytest.mark.timeout(60)
def test_error_answers_and_low_battery_land(procs: Processes, router: str, zsession: zenoh.Session) -> None:
    stack = Stack.start(procs, router, session=zsession)
    stack.start_sim()
    stack.start_driver()
    stack.take_off()

    stack.fault_applied(SimFaults(error_replies=True))
    stack.put("forward 50")
    stack.wait_event("1", 5.0, "error answer", type="answered", cmd="forward 50", reply="error")
    stack.wait_event(
        "1", 5.0, "fail-safe landing", type="failsafe", action="land", reason="error answer to forward 50"
    )
    stack.wait_event("1", 5.0, "land sent", type="sent", cmd="land", source="driver")
    status = stack.status()
    assert status is not None and status.failsafe == "error answer to forward 50"
    stack.fault(SimFaults(clear=True))  # the sim refused `land` too: the driver lands again
    stack.wait_landed(timeout=10.0)

    stack.events["1"].items.clear()
    stack.take_off()
    stack.fault(SimFaults(battery=9.0))
    stack.wait_event("1", 5.0, "battery warning", type="battery", level=9)
    assert stack.flying()
    assert not stack.has_event("1", type="failsafe")
    stack.fault(SimFaults(battery=4.0))
    stack.wait_event("1", 5.0, "critical battery", type="battery", level=4)
    stack.wait_event(
        "1", 5.0, "fail-safe landing", type="failsafe", action="land", reason="battery critical (4 %)"
    )
    stack.wait_landed(timeout=10.0)
    assert [e.level for e in stack.events["1"].snapshot() if e.type == "battery"] == [9, 4]


@pytest.mark.timeout(60)
def test_controller_killed_hover_then_land_and_a_return_cancels(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    stack.start_sim()
    stack.start_driver("--grace", "3")

    def controller(name: str):
        proc = procs.start(
            f"controller-{name}",
            "-m",
            "tests.reliability.controller",
            "--zenoh",
            router,
            "--id",
            "1",
            "--name",
            name,
        )
        stack.wait_event("1", 10.0, f"controller {name} seen", type="controller", reason=f"joined {name}")
        return proc

    first = controller("a")
    stack.take_off()
    first.signal(signal.SIGKILL)
    hover = stack.wait_event("1", 5.0, "hover", type="failsafe", action="hover", reason="controller lost")
    stack.wait_event("1", 3.0, "stop sent", type="sent", cmd="stop", source="driver")
    time.sleep(1.0)
    truth = stack.truth["1"].last()
    assert truth.flying and abs(truth.vx) < 0.1 and abs(truth.vy) < 0.1
    land = stack.wait_event("1", 6.0, "land after grace", type="failsafe", action="land")
    assert land.t - hover.t >= 2.9
    stack.wait_landed(timeout=10.0)

    second = controller("b")
    stack.take_off()
    stack.events["1"].items.clear()  # before the kill, or its hover may come first and be cleared
    second.signal(signal.SIGKILL)
    stack.wait_event("1", 5.0, "hover", type="failsafe", action="hover", reason="controller lost")
    controller("c")
    stack.wait_event("1", 5.0, "landing cancelled", type="failsafe", action="cancel")
    time.sleep(3.5)
    assert stack.flying()
    assert not stack.has_event("1", type="failsafe", action="land")


@pytest.mark.timeout(90)
def test_idle_driver_keeps_the_sim_up_idle_limit_lands_and_a_killed_driver_leaves_it_to_the_watchdog(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    # drones 1 and 2 on a driver with the default idle limit (1 with a controller token, 2 without);
    # drone 3 on a second driver with a short idle limit
    stack = Stack.start(procs, router, ids=["1", "2", "3"], session=zsession)
    stack.start_sim()
    main = stack.new_driver(["1", "2"])
    short = stack.new_driver(["3"], "--idle-limit", "3", "--grace", "1")
    procs.start(
        "controller-x", "-m", "tests.reliability.controller", "--zenoh", router, "--id", "1", "--name", "x"
    )
    stack.wait_event("1", 10.0, "controller x seen", type="controller", reason="joined x")
    for i in ("1", "2", "3"):
        stack.put("takeoff", i)
    for i in ("1", "2", "3"):
        wait_until(lambda i=i: (t := stack.truth[i].last()) and t.flying and t.z > 0.7, 10.0, what=f"{i} up")
    took_off = time.monotonic()

    hover = stack.wait_event("3", 8.0, "idle hover", type="failsafe", action="hover")
    land = stack.wait_event("3", 4.0, "idle land", type="failsafe", action="land", reason="idle for 3 s")
    assert land.t - hover.t >= 0.9
    stack.wait_landed("3", timeout=10.0)

    time.sleep(max(0.0, took_off + 20.0 - time.monotonic()))
    assert stack.flying("1") and stack.flying("2"), "the drone's 15 s watchdog landed an idle drone"
    assert not stack.has_event("1", type="failsafe") and not stack.has_event("2", type="failsafe")

    killed = time.monotonic()
    main.signal(signal.SIGKILL)
    time.sleep(12.0)
    assert stack.flying("1") and stack.flying("2")
    stack.wait_landed("1", timeout=10.0)
    stack.wait_landed("2", timeout=2.0)
    assert time.monotonic() - killed >= 14.0
    assert short.alive()


@pytest.mark.timeout(90)
def test_router_restart_within_grace_keeps_flying_and_a_lasting_loss_lands(procs: Processes) -> None:
    port = free_tcp_port()
    endpoint = start_router(procs, port)
    with zenoh.open(client_config(endpoint)) as session:
        stack = Stack.start(procs, endpoint, session=session)
        stack.start_sim()
        driver = stack.start_driver("--grace", "5")
        procs.start(
            "controller-r",
            "-m",
            "tests.reliability.controller",
            "--zenoh",
            endpoint,
            "--id",
            "1",
            "--name",
            "r",
        )
        stack.wait_event("1", 10.0, "controller r seen", type="controller", reason="joined r")
        stack.take_off()

        procs.procs[0].signal(signal.SIGKILL)
        time.sleep(1.0)
        start_router(procs, port)
        stack.wait_event("1", 10.0, "landing cancelled", type="failsafe", action="cancel")
        time.sleep(5.0)
        assert stack.flying()
        assert not stack.has_event("1", type="failsafe", action="land")
        assert "router lost" in driver.log()

        procs.procs[-1].signal(signal.SIGKILL)
        wait_until(
            lambda: "router lost for 5 s action=land" in driver.log(), 10.0, what="landing after the grace"
        )
        start_router(procs, port)
        stack.wait_landed(timeout=15.0)
