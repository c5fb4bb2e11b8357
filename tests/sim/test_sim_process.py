"""`python -m services.sim` end to end: UDP clients, truth and faults over a real Zenoh router."""

from __future__ import annotations

import json
import signal

import pytest
import zenoh

from common import addressing, keys
from common.liveliness import alive_keys
from common.models import SimTruth
from tests.sim.helpers import UdpClient
from tests.support import (
    Collector,
    Proc,
    Processes,
    Stack,
    client_config,
    free_tcp_port,
    free_udp_port,
    start_router,
    wait_alive,
    wait_until,
)


def start_sim(procs: Processes, zenoh_arg: str, *ids: str) -> tuple[Proc, list[UdpClient]]:
    stack = Stack.start(procs, zenoh_arg, ids=ids)
    base = stack.sim_base
    proc = stack.service("sim", "--state-port", str(free_udp_port()))
    numbers = addressing.drone_numbers(list(ids))
    clients = [UdpClient((addressing.drone_address(base, numbers[i]), 8889), timeout=0.5) for i in ids]
    wait_until(lambda: clients[0].ask("command") == "ok", 15.0, what="the sim to answer `command`")
    for c in clients:
        c.sock.settimeout(5.0)
    return proc, clients


@pytest.mark.timeout(60)
def test_two_drones_fly_independently_and_truth_shows_it(procs, router, zsession):
    truth = Collector(zsession, "tello/*/sim/truth", SimTruth)
    proc, (one, two) = start_sim(procs, router, "1", "2")
    assert two.ask("command") == "ok"
    assert one.ask("takeoff") == "ok" and two.ask("takeoff") == "ok"
    assert one.ask("forward 50") == "ok"
    assert two.ask("cw 90") == "ok"
    t1 = truth.wait_for(lambda t: t.id == "1" and t.x > 0.45, 3.0, "drone 1 forward")
    t2 = truth.wait_for(lambda t: t.id == "2" and t.yaw < -89, 3.0, "drone 2 turned")
    assert t1.yaw == pytest.approx(0.0, abs=0.5) and t1.flying
    assert abs(t2.x) < 0.01 and t2.flying
    assert alive_keys(zsession, "tello/*/alive/sim", timeout=2.0) == {
        keys.alive("1", "sim"),
        keys.alive("2", "sim"),
    }
    one.close()
    two.close()
    proc.signal(signal.SIGTERM)
    assert proc.popen.wait(10) == 0


@pytest.mark.timeout(60)
def test_a_fault_over_zenoh_drops_replies_and_clear_restores_them(procs, router, zsession):
    proc, (one, two) = start_sim(procs, router, "1", "2")
    assert two.ask("command") == "ok"
    wait_alive(zsession, ["1"], "sim", timeout=10.0)
    zsession.put(keys.sim_faults("1"), json.dumps({"drop_replies": True}))
    wait_until(lambda: one.ask("battery?", timeout=0.3) is None, 5.0, what="replies dropped")
    assert one.ask("battery?", timeout=0.5) is None
    assert two.ask("battery?") == "100"  # the other drone is untouched
    zsession.put(keys.sim_faults("1"), b"\x93garbage")  # invalid: logged, ignored
    zsession.put(keys.sim_faults("1"), json.dumps({"drop_replies": 7}))
    zsession.put(keys.sim_faults("1"), json.dumps({"clear": True}))
    wait_until(lambda: one.ask("battery?", timeout=0.3) == "100", 5.0, what="replies restored")
    assert proc.alive()
    assert "invalid fault injection ignored" in proc.log()


@pytest.mark.timeout(60)
def test_udp_answers_without_a_router_and_truth_starts_when_one_appears(procs):
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc, (one,) = start_sim(procs, endpoint, "1")
    assert one.ask("takeoff") == "ok"
    start_router(procs, port)
    with zenoh.open(client_config(endpoint)) as session:
        truth = Collector(session, keys.sim_truth("1"), SimTruth)
        got = truth.wait_for(lambda t: t.flying, 15.0, "truth once the router is up")
        assert got.z == pytest.approx(0.8, abs=0.01)
    assert one.ask("land") == "ok"
    assert proc.alive()
