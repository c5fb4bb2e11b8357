"""The driver process against a fake drone socket: pacing, rc latest-wins, land jumps, spoofed state, a move
whose answer never comes."""

from __future__ import annotations

import signal
import socket
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.addressing import nth_address
from common.models import StateFrame
from tests.driver.test_validation import INVALID
from tests.support import (
    BLOCK,
    Collector,
    Processes,
    Stack,
    fake_drone,
    free_tcp_port,
    state_text,
    wait_until,
)


@pytest.mark.timeout(60)
def test_burst_is_paced_rc_is_latest_wins_land_jumps_and_spoofs_are_dropped(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    drone = fake_drone(stack.local_base, stack.sim_base)
    try:
        states = Collector(zsession, keys.state("1"), StateFrame)
        stack.start_driver("--pacing", "0.1", "--keepalive", "10")

        start = len(drone.texts())
        for _ in range(20):
            stack.put("speed 50")
        wait_until(
            lambda: drone.texts()[start:].count("speed 50") == 20, 10.0, what="20 speed commands at the drone"
        )
        times = drone.times()[start:]
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert min(gaps) >= 0.09, gaps  # 0.1 s pacing, minus scheduling jitter

        start = len(drone.texts())
        for k in range(50):
            stack.put(f"rc 0 {k} 0 0")
        wait_until(lambda: "rc 0 49 0 0" in drone.texts()[start:], 5.0, what="the newest rc")
        rcs = [t for t in drone.texts()[start:] if t.startswith("rc")]
        assert rcs[-1] == "rc 0 49 0 0"
        assert len(rcs) < 25, rcs  # older ones were replaced while waiting for their slot

        start = len(drone.texts())
        for d in (100, 110, 120, 130):
            stack.put(f"forward {d}")
        wait_until(lambda: "forward 100" in drone.texts()[start:], 5.0, what="the first move")
        stack.put("land")
        wait_until(lambda: "land" in drone.texts()[start:], 5.0, what="land")
        sent = drone.texts()[start:]
        assert sent[sent.index("forward 100") + 1] == "land"
        assert not {"forward 110", "forward 120", "forward 130"} & set(sent)
        # The event leaves through the driver's publisher thread: it may follow `land` on the wire.
        wait_until(
            lambda: stack.has_event("1", type="failed", cmd="forward 100", reason="superseded by land"),
            5.0,
            what="forward 100 failed, superseded by land",
        )

        spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        spoofer.bind((nth_address(stack.sim_base, 100), 0))
        try:
            for _ in range(5):
                spoofer.sendto(state_text(bat=11, h=300), drone.driver)
        finally:
            spoofer.close()
        wait_until(
            lambda: (s := stack.status()) and s.foreign_datagrams >= 5, 5.0, what="foreign datagrams counted"
        )
        n = len(states.snapshot())
        wait_until(lambda: len(states.snapshot()) >= n + 5, 5.0, what="more state frames")
        frames = states.snapshot()
        assert frames and all(f.bat == 55 and f.h == 0 for f in frames)
        assert [f.seq for f in frames] == sorted(f.seq for f in frames)
        assert not stack.has_event("1", type="battery")
    finally:
        drone.close()


@pytest.mark.timeout(30)
def test_link_runs_without_a_router_and_the_driver_still_stops_cleanly(procs: Processes) -> None:
    stack = Stack.start(procs, f"tcp/127.0.0.1:{free_tcp_port()}")  # no router listens there
    drone = fake_drone(stack.local_base, stack.sim_base)
    try:
        driver = stack.service("driver", "--keepalive", "0.5")
        wait_until(lambda: drone.texts().count("battery?") >= 2, 10.0, what="keepalives with no router")
        assert drone.texts()[0] == "command"
        driver.signal(signal.SIGTERM)
        driver.popen.wait(10.0)
        assert driver.popen.returncode == 0
    finally:
        drone.close()


@pytest.mark.timeout(40)
def test_invalid_commands_through_zenoh_reach_nothing_and_the_next_valid_one_flies(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    drone = fake_drone(stack.local_base, stack.sim_base)
    try:
        stack.start_driver("--keepalive", "10")
        start = len(drone.texts())
        for _, payload in INVALID:
            zsession.put(keys.cmd("1"), payload, congestion_control=BLOCK)
        wait_until(
            lambda: len([e for e in stack.events["1"].snapshot() if e.type == "rejected"]) == len(INVALID),
            10.0,
            what="a rejection for every invalid command",
        )
        assert all(e.reason for e in stack.events["1"].snapshot() if e.type == "rejected")
        stack.put("speed 50")
        wait_until(lambda: "speed 50" in drone.texts()[start:], 5.0, what="the valid command")
        assert drone.texts()[start:] == ["speed 50"]
        assert stack.driver is not None and stack.driver.alive()
    finally:
        drone.close()


@pytest.mark.timeout(40)
def test_a_flying_drone_that_never_answers_a_move_gets_it_once_and_the_next_command_flies(
    procs: Processes, router: str, zsession: zenoh.Session, tmp_path: Path
) -> None:
    stack = Stack.start(procs, router, session=zsession)
    drone = fake_drone(stack.local_base, stack.sim_base, h=80)  # in the air; moves are never answered
    try:
        # forward 50 is awaited 0.5 s + 50 cm at 50 cm/s
        stack.start_driver(config={"timeout_move_s": 0.5, "keepalive_s": 10.0})
        wait_until(lambda: (s := stack.status()) is not None and s.flying, 5.0, what="driver sees it flying")
        start = len(drone.texts())
        zsession.put(
            keys.cmd("1"), b'{"cmd": "forward", "args": [50], "token": "f1"}', congestion_control=BLOCK
        )
        failed = stack.wait_event("1", 10.0, "forward 50 failed", type="failed", token="f1")
        assert failed.reason == "no answer within 1.5 s; not repeated, outcome unknown (the link is up)"
        assert drone.texts()[start:] == ["forward 50", "battery?"]  # the move once, then the probe
        stack.put("cw 90")
        wait_until(lambda: "cw 90" in drone.texts()[start:], 5.0, what="the next command at the drone")
        sent = drone.texts()[start:]
        assert sent.count("forward 50") == 1 and "land" not in sent
        status = stack.status()
        assert status is not None and status.link == "up" and status.flying and status.failsafe is None
        assert status.retried == 0 and status.failed == 1
        assert not stack.has_event("1", type="failsafe")
    finally:
        drone.close()
