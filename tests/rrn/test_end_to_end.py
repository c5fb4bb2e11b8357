"""rrn with the whole stack as processes: router, sim, driver, twin, rrn; one stack for the module.

The route starts in the air: take off (not recorded), record `forward 50`,
`cw 90`, `forward 50`, stop; each test first flies back to the start pose
(the twin's pose steers a `go` and a turn), clears the sim's faults, then
repeats the route.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.liveliness import is_alive
from common.models import Command, Event, Pose, RrnStatus, SimFaults, SimTruth
from common.session import put_msg
from services.rrn.repeat import go_commands, rotation_to
from services.rrn.route import Pose4
from tests import support
from tests.support import (
    Collector,
    Processes,
    client_config,
    start_router,
    stopped_at_the_end,
    truth_now,
    wait_alive,
    wait_until,
)

pytestmark = pytest.mark.timeout(90)

START = Pose4(0.0, 0.0, 0.8, 0.0)
RADIUS = 0.3
DRIFT = (0.0, 0.15)  # m/s to the left: about 0.3 m off by the second check of the open loop


class Stack:
    def __init__(self, procs: Processes, tmp: Path):
        self.procs = procs
        self.endpoint = start_router(procs)
        support.Stack.start(procs, self.endpoint, ("sim", "driver", "twin", "rrn"), tmp=tmp)
        self.session = zenoh.open(client_config(self.endpoint))
        s = self.session
        self.status = Collector(s, keys.rrn_status("1"), RrnStatus)
        self.events = Collector(s, keys.events("1"), Event)
        self.poses = Collector(s, keys.twin_pose("1"), Pose)
        self.truth = Collector(s, keys.sim_truth("1"), SimTruth)
        self.tokens = itertools.count()
        # The test is the pilot, and holds a controller token as teleop does, so the driver's deadman
        # does not hover and land the drone whenever rrn's token goes at the end of a repeat.
        self.pilot_token = s.liveliness().declare_token(keys.alive_control("1", "test-pilot"))
        wait_alive(s, ["1"], "rrn", timeout=20.0)
        wait_until(lambda: (p := self.poses.last()) is not None and not p.stale, 20, what="a fresh twin pose")

    def fly(self, text: str, timeout: float = 20.0) -> Event:
        """Send a pilot command and wait for its outcome."""
        token = f"pilot-{next(self.tokens)}"
        c = Command.from_text(text, source="pilot", token=token)
        put_msg(self.session, keys.cmd("1"), c)
        if not c.answered:
            return self.events.wait_for(
                lambda e: e.token == token and e.type in ("sent", "rejected"), timeout, text
            )
        outcome = self.events.wait_for(
            lambda e: e.token == token and e.type in ("answered", "failed", "rejected"),
            timeout,
            f"outcome of {text}",
        )
        assert outcome.type == "answered" and outcome.reply == "ok", outcome
        return outcome

    def pose(self) -> Pose4:
        p = self.poses.last()
        assert p is not None
        return Pose4(p.x, p.y, p.z, p.yaw)

    def fault(self, faults: SimFaults) -> None:
        put_msg(self.session, keys.sim_faults("1"), faults)

    def control(self, text: str) -> None:
        self.session.put(keys.rrn_control("1"), text)

    def back_to_start(self) -> None:
        self.fault(SimFaults(clear=True, drift=(0.0, 0.0)))
        for _ in range(3):
            time.sleep(0.5)
            here = self.pose()
            for g in go_commands(here, START, 100):
                self.fly(g.sdk_text())
            turn = rotation_to(self.pose().yaw, START.yaw)
            if turn is not None:
                self.fly(turn.sdk_text())
            if self.pose().distance(START) < 0.15 and abs(self.pose().yaw) < 3:
                return
        raise AssertionError(f"could not fly back to the start pose, at {self.pose()}")

    def repeat(self, mode: str) -> RrnStatus:
        """Start a repeat of the recorded route and wait for its end."""
        n = len(self.status.snapshot())
        self.control(f"repeat last {mode}")
        return wait_until(
            lambda: next(
                (s for s in self.status.snapshot()[n:] if s.state in ("done", "aborted", "refused")), None
            ),
            60,
            what=f"{mode} repeat to end",
        )

    def rrn_commands_since(self, t0: float) -> list[Event]:
        return [e for e in self.events.snapshot() if e.type == "accepted" and e.source == "rrn" and e.t >= t0]

    def close(self) -> None:
        self.pilot_token.undeclare()
        self.session.close()


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    base = tmp_path_factory.mktemp("rrn-e2e")
    with stopped_at_the_end(base) as procs:
        st = Stack(procs, base)
        st.fly("takeoff")
        st.control("record")
        st.status.wait_for(lambda s: s.state == "recording", 5, "recording")
        for text in ("forward 50", "cw 90", "forward 50"):
            st.fly(text)
            time.sleep(1.0)  # the pilot's pause
        st.control("stop")
        st.status.wait_for(lambda s: s.state == "idle" and s.steps == 3, 5, "route recorded")
        yield st
        st.close()


def test_open_loop_without_drift_completes_with_every_step_within_the_radius(stack: Stack):
    stack.back_to_start()
    t0 = time.time()
    end = stack.repeat("open")
    assert end.state == "done", end.reason
    assert [e.cmd for e in stack.rrn_commands_since(t0)] == ["forward 50", "cw 90", "forward 50"]
    checks = [
        s for s in stack.status.snapshot() if s.state == "repeating" and s.t >= t0 and s.deviation is not None
    ]
    assert checks and all(s.deviation <= RADIUS for s in checks)
    assert end.deviation is not None and end.deviation <= RADIUS


def test_open_loop_with_drift_aborts_with_stop_and_the_drone_hovers(stack: Stack):
    stack.back_to_start()
    stack.fault(SimFaults(drift=DRIFT))
    t0 = time.time()
    end = stack.repeat("open")
    assert end.state == "aborted", end
    assert end.step is not None and end.step >= 1
    assert end.deviation is not None and end.deviation > RADIUS
    assert f"step {end.step}" in (end.reason or "")
    wait_until(
        lambda: [e.cmd for e in stack.rrn_commands_since(t0)][-1:] == ["stop"], 5, what="rrn's stop accepted"
    )
    assert len(stack.rrn_commands_since(t0)) == end.step + 1  # the steps before the failed check, then stop
    time.sleep(1.0)
    truth = truth_now(stack.truth)  # the drone as it is now, not the last truth received, which may be older
    own = math.hypot(truth.vx - DRIFT[0], truth.vy - DRIFT[1])  # the wind moves it; the drone itself does not
    assert own < 0.1 and abs(truth.vz) < 0.1


def test_closed_loop_with_the_same_drift_completes_within_the_radius(stack: Stack):
    stack.back_to_start()
    stack.fault(SimFaults(drift=DRIFT))
    t0 = time.time()
    end = stack.repeat("closed")
    assert end.state == "done", end.reason
    assert any(e.cmd and e.cmd.startswith("go ") for e in stack.rrn_commands_since(t0))
    checks = [
        s for s in stack.status.snapshot() if s.state == "repeating" and s.t >= t0 and s.deviation is not None
    ]
    assert checks and all(s.deviation <= RADIUS for s in checks)


def test_a_pilot_command_during_a_repeat_aborts_it(stack: Stack):
    stack.back_to_start()
    n = len(stack.status.snapshot())
    stack.control("repeat last open")
    wait_until(lambda: any(s.state == "repeating" for s in stack.status.snapshot()[n:]), 5, what="repeating")
    time.sleep(0.5)
    stack.fly("stop", timeout=10)
    end = stack.status.wait_for(
        lambda s: s.state == "aborted" and "pilot" in (s.reason or ""), 5, "aborted by pilot"
    )
    assert "pilot command 'stop'" in (end.reason or "")
    wait_until(
        lambda: not is_alive(stack.session, keys.alive_control("1", "rrn"), timeout=1.0),
        5,
        what="controller token gone",
    )
