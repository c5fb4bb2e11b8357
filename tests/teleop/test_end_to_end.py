"""Teleop with the real sim, driver and twin: keys fly the simulated drone; a dead station lands it."""

from __future__ import annotations

import importlib.util
import signal
import time

import pytest
import zenoh

from common import keys
from common.models import DriverStatus, FlightState, SimFaults, SimTruth
from common.session import put_msg
from tests.support import Collector, Processes, Stack, get_one, wait_until
from tests.teleop.harness import PtyTeleop, make_cockpit, run_cockpit, text_of, until

pytestmark = pytest.mark.skipif(
    any(importlib.util.find_spec(f"services.{s}.__main__") is None for s in ("sim", "driver", "twin")),
    reason="needs the sim, driver and twin services",
)


def start_stack(procs: Processes, router: str, session: zenoh.Session) -> None:
    """Sim, driver (2 s grace) and twin, waited for until the driver's link is up."""
    Stack.start(procs, router, ("sim", "driver", "twin"), config={"driver": {"grace_s": 2.0}})
    wait_until(lambda: driver_up(session), 20.0, interval=0.2, what="driver link up")


def driver_up(session: zenoh.Session) -> bool:
    replies = get_one(session, keys.driver_status("1"), DriverStatus, timeout=1.0)
    return bool(replies) and replies[0].link == "up"


@pytest.mark.timeout(60)
def test_takeoff_then_held_w_flies_the_sim_forward_and_the_cockpit_follows(
    procs, router: str, zsession: zenoh.Session, tmp_path
):
    truth = Collector(zsession, keys.sim_truth("1"), SimTruth)
    start_stack(procs, router, zsession)
    cockpit = make_cockpit(router, ["1"], tmp_path)
    seen_states: set[str] = set()
    xs_shown: list[str] = []

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await until(pilot, lambda: "link up" in text_of(app, "#link"), 10.0, "cockpit: driver link up")
        await pilot.press("t")
        await until(pilot, lambda: "answered ok" in text_of(app, "#commands"), 15.0, "takeoff answered ok")
        start_x = truth.last().x
        for _ in range(40):  # W held for 2 s: the terminal's auto-repeat every 50 ms
            await pilot.press("w")
            await pilot.pause(0.05)
            s = cockpit.fleet.snapshot("1")
            if s.pose is not None:
                seen_states.add(s.pose.flight_state.value)
            xs_shown.append(next((r for r in text_of(app, "#twin").splitlines() if r.startswith("x ")), ""))
        assert truth.last().x - start_x > 0.3
        assert FlightState.MOVING_FORWARDS.value in seen_states
        assert len(set(xs_shown)) > 5  # the position on screen kept changing
        await pilot.press("space")
        await pilot.press("l")
        await until(pilot, lambda: not truth.last().flying, 15.0, "landed")

    run_cockpit(cockpit, body)


@pytest.mark.timeout(60)
def test_battery_fault_at_9_percent_turns_the_cockpit_warning_red(
    procs, router: str, zsession: zenoh.Session, tmp_path
):
    start_stack(procs, router, zsession)
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await until(pilot, lambda: app.query_one("#battery").has_class("ok"), 10.0, "battery shown")
        assert not app.query_one("#battery-warning").display
        put_msg(zsession, keys.sim_faults("1"), SimFaults(battery=9.0))
        await until(pilot, lambda: app.query_one("#battery").has_class("critical"), 10.0, "red battery")
        assert app.query_one("#battery-warning").display
        assert "BATTERY 9%" in text_of(app, "#battery-warning")

    run_cockpit(cockpit, body)


@pytest.mark.timeout(60)
def test_killing_the_station_while_flying_hovers_then_lands_the_drone(
    procs, router: str, zsession: zenoh.Session, tmp_path
):
    truth = Collector(zsession, keys.sim_truth("1"), SimTruth)
    start_stack(procs, router, zsession)
    tp = PtyTeleop(procs, "--id", "1", "--zenoh", router, "--log-dir", str(tmp_path))
    wait_until(lambda: "link up" in tp.output(), 15.0, what="cockpit: driver link up")
    tp.type("t")
    wait_until(lambda: truth.last() and truth.last().flying and truth.last().z > 0.6, 15.0, what="airborne")
    time.sleep(1.0)  # takeoff answered: sticks are taken
    for _ in range(15):
        tp.type("w")
        time.sleep(0.05)
    wait_until(lambda: truth.last().vx > 0.2, 5.0, what="moving forward")
    killed_at = time.time()
    tp.popen.send_signal(signal.SIGKILL)
    hover = truth.wait_for(
        lambda t: t.t > killed_at and t.flying and abs(t.vx) < 0.05 and abs(t.vy) < 0.05, 5.0, "hover"
    )
    landed = truth.wait_for(lambda t: t.t > hover.t and not t.flying, 25.0, "landed by the deadman")
    assert landed.z < 0.1
    assert hover.t - killed_at < 3.0
