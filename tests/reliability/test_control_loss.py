"""Losing the controller while flying: a frozen pilot, a router restart, a killed rrn.

The driver's deadman hovers the drone when its last controller token goes
(a frozen process's token goes after the controllers' 2 s Zenoh lease; a
router's death takes every token at once) and lands it after the grace
period unless a controller comes back.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.models import Command, Event, FlightState
from common.session import CONTROLLER_LEASE_MS
from services.rrn.route import Pose4, RouteWriter
from tests.support import Probe, Stack, client_config, free_tcp_port, start_router, wait_until

LEASE_S = CONTROLLER_LEASE_MS / 1000
GRACE_S = 6.0
LANDING_S = 0.8 / 0.5  # the sim descends at 0.5 m/s from 0.8 m

SERVICES = ("sim", "driver", "twin", "rrn")  # the stack these tests start


def controllers(watch: Probe) -> tuple[str, ...]:
    status = watch.status()
    return status.controllers if status is not None else ()


def landings(watch: Probe, after: float) -> list[Event]:
    return [e for e in watch.events_of("failsafe", after) if e.action == "land"]


def moving_forward(watch: Probe, after: float) -> bool:
    last = watch.truth.last()
    return last is not None and last.t > after and last.vx > 0.5


@pytest.mark.timeout(100)
def test_a_frozen_pilot_and_a_router_restart_hover_the_drone_and_only_a_lasting_loss_lands_it(
    procs, tmp_path
):
    port = free_tcp_port()
    endpoint = start_router(procs, port)
    router = procs.procs[-1]
    stack = Stack.start(procs, endpoint, config={"driver": {"grace_s": GRACE_S}}, tmp=tmp_path)
    stack.service("sim")
    stack.service("driver")
    stack.service("twin")
    stack.service("rrn")
    pilot = stack.controller("pilot")
    with zenoh.open(client_config(endpoint)) as session:
        watch = Probe(session)
        wait_until(
            lambda: "pilot" in controllers(watch), 30.0, interval=0.2, what="the driver sees the pilot"
        )
        watch.take_off()

        # 1. The pilot freezes during a long move: hover within the lease, no landing yet.
        watch.put("forward 500")
        wait_until(lambda: moving_forward(watch, time.time() - 0.2), 5.0, what="flying forward 500")
        frozen = time.time()  # before the signal: a descheduled test would stamp it late
        pilot.signal(signal.SIGSTOP)
        hover = watch.hover_after(frozen, LEASE_S + 3.0)
        assert hover.t - frozen < LEASE_S + 1.5  # lease, then the stop and the deceleration from 1 m/s
        print(f"frozen pilot: hover {hover.t - frozen:.2f} s after SIGSTOP")
        watch.events.wait_for(
            lambda e: e.type == "failsafe" and e.action == "hover" and e.t > frozen,
            2.0,
            "failsafe hover event",
        )

        # 2. It thaws within the grace period: the landing is called off and commands fly again.
        pilot.signal(signal.SIGCONT)
        wait_until(
            lambda: "pilot" in controllers(watch), GRACE_S, interval=0.1, what="the pilot's token back"
        )
        assert time.time() - hover.t < GRACE_S
        t0 = time.time()
        watch.put("cw 30")
        watch.answered("cw 30", t0, 10.0)
        wait_until(
            lambda: time.time() > hover.t + GRACE_S + 1.0, GRACE_S + 2.0, interval=0.1, what="grace over"
        )
        # `flying` stays true while a landing descends: the driver's events say whether one began.
        assert not landings(watch, frozen), "a landing began although the pilot came back"
        assert all(s.flying for s in watch.truth.snapshot() if s.t > frozen), (
            "landed although the pilot came back"
        )

        # 3. The router dies during a long move and comes back on the same port within the grace period.
        watch.put("forward 500")
        wait_until(lambda: moving_forward(watch, time.time() - 0.2), 5.0, what="flying forward 500 again")
        before = watch.last_truth()
        killed = time.time()
        router.signal(signal.SIGKILL)
        time.sleep(1.0)
        start_router(procs, port)
        back = time.time()
        expected = {keys.alive(stack.drone_id, s) for s in SERVICES} | {
            keys.alive_control(stack.drone_id, "pilot")
        }
        wait_until(
            lambda: expected <= watch.tokens(),
            5.0,
            interval=0.1,
            what=f"every token back: {sorted(expected)}",
        )
        first = watch.truth.wait_for(lambda s: s.t > back, 5.0, "truth again")
        # Still flying, and stopped where the router went: the rest of `forward 500` was not flown.
        assert first.flying and abs(first.vx) < 0.1, first
        assert first.x - before.x < 0.6, (before, first)
        print(
            f"router back {back - killed:.2f} s after the kill; tokens back {time.time() - back:.2f} s later; "
            f"{first.x - before.x:.2f} m flown meanwhile (the move would have gone on at 1 m/s)"
        )
        assert (
            wait_until(lambda: watch.status(), 5.0, interval=0.2, what="driver status answers").link == "up"
        )
        wait_until(watch.fresh_pose, 5.0, interval=0.2, what="a fresh twin pose")
        assert watch.rrn_status() is not None
        watch.state.wait_for(lambda f: f.recv_time > back, 5.0, "state frames again")
        t0 = time.time()
        watch.put("ccw 30")
        watch.answered("ccw 30", t0, 10.0)
        wait_until(
            lambda: time.time() > killed + GRACE_S + 1.5, GRACE_S + 3.0, interval=0.1, what="grace over"
        )
        assert not landings(watch, killed), "a landing began although the router came back"
        assert all(s.flying for s in watch.truth.snapshot() if s.t > killed), (
            "landed although the router came back"
        )
        assert not stack.exited(), stack.exited()

        # 4. The pilot freezes for good: hover, then land once the grace period has run out.
        frozen = time.time()  # before the signal: a descheduled test would stamp it late
        pilot.signal(signal.SIGSTOP)
        landing = watch.truth.wait_for(
            lambda s: s.t > frozen and s.flight_state is FlightState.LANDING,
            LEASE_S + GRACE_S + 5.0,
            "landing",
        )
        assert landing.t - frozen > GRACE_S  # not before the grace period
        assert landing.t - frozen < LEASE_S + GRACE_S + 2.0
        watch.landed_after(landing.t, LANDING_S + 3.0)
        wait_until(lambda: landings(watch, frozen), 2.0, what="the fail-safe landing's event")
        pilot.signal(signal.SIGCONT)
        assert not stack.exited(), stack.exited()
        watch.close()


def write_route(routes_dir: Path, name: str) -> None:
    writer = RouteWriter(routes_dir / "1" / f"{name}.csv", "1", time.time(), "ground", Pose4(0, 0, 0, 0))
    writer.append(0.0, Command.from_text("takeoff"), Pose4(0, 0, 0, 0))
    writer.append(3.0, Command.from_text("forward 400"), Pose4(0, 0, 0.8, 0))
    writer.finish(8.0, Pose4(4.0, 0, 0.8, 0))


@pytest.mark.timeout(80)
def test_rrn_killed_during_a_repeat_hovers_the_drone_then_lands_it(procs, router, zsession, tmp_path):
    grace = 3.0
    stack = Stack.start(procs, router, config={"driver": {"grace_s": grace}}, tmp=tmp_path)
    write_route(stack.routes_dir, "line")
    stack.service("sim")
    stack.service("driver")
    stack.service("twin")
    rrn = stack.service("rrn")
    watch = Probe(zsession)
    wait_until(watch.link_up, 30.0, interval=0.2, what="driver link up")
    wait_until(watch.fresh_pose, 20.0, interval=0.2, what="a fresh twin pose")
    wait_until(lambda: keys.alive("1", "rrn") in watch.tokens(), 20.0, interval=0.2, what="rrn up")
    zsession.put(keys.rrn_control("1"), b"repeat line open")
    wait_until(
        lambda: moving_forward(watch, time.time() - 0.2), 25.0, interval=0.05, what="repeat flying forward"
    )
    assert "rrn" in controllers(watch)
    before = watch.last_truth()
    killed = time.time()  # before the kill: stamped after, a descheduled test may put it after the hover
    rrn.signal(signal.SIGKILL)
    # A killed process's token goes within milliseconds: the drone brakes at once (sim truth, 10 Hz).
    braking = watch.truth.wait_for(lambda s: s.t > killed and s.vx < before.vx - 0.3, 2.0, "braking")
    assert braking.t - killed < 0.5
    hover = watch.hover_after(killed, 3.0)
    assert hover.t - killed < 1.5  # and still after the 0.5 s it takes to stop from 1 m/s
    print(
        f"rrn killed at {before.vx:.2f} m/s: braking after {braking.t - killed:.2f} s, "
        f"hover after {hover.t - killed:.2f} s"
    )
    landing = watch.truth.wait_for(
        lambda s: s.t > killed and s.flight_state is FlightState.LANDING,
        grace + 5.0,
        "landing after the grace period",
    )
    assert grace - 0.5 < landing.t - killed < grace + 2.0
    watch.landed_after(landing.t, LANDING_S + 3.0)
    kinds = [(e.type, e.action) for e in watch.events_of("failsafe", killed)]
    assert kinds[:2] == [("failsafe", "hover"), ("failsafe", "land")], kinds
    watch.close()
