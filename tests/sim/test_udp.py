"""The UDP edge on a private loopback base, with plain sockets."""

from __future__ import annotations

import socket
import struct
import time

import pytest

from common import sdk
from common.models import SimFaults
from services.sim.udp import SimBindError, UdpServer
from services.sim.world import World, WorldParams
from tests.sim.helpers import RunningSim, UdpClient
from tests.support import free_udp_port, private_loopback_base, wait_until


@pytest.fixture
def state_sock():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", free_udp_port()))
    sock.settimeout(3.0)
    yield sock
    sock.close()


@pytest.fixture
def sim(state_sock):
    running = RunningSim(["1", "2"], private_loopback_base(), 8889, state_sock.getsockname()[1])
    yield running
    running.close()


@pytest.mark.timeout(20)
def test_replies_and_state_come_from_the_drones_own_address(sim, state_sock):
    with UdpClient(sim.addresses[0]) as client:
        assert client.ask("command") == "ok"
        data, src = state_sock.recvfrom(2048)
        assert src == sim.addresses[0]
        assert sdk.parse_state_text(data)["bat"] == 100
        assert client.ask("takeoff") == "ok"
        assert client.ask("forward 50") == "ok"
        wait_until(lambda: sim.edge.last("1").x > 0.45, 2.0, what="truth after forward 50")
        assert not sim.edge.last("2").flying
        heights = [sdk.parse_state_text(state_sock.recvfrom(2048)[0])["h"]]
        while heights[-1] != 80 and len(heights) < 100:
            heights.append(sdk.parse_state_text(state_sock.recvfrom(2048)[0])["h"])
        assert heights[0] < 40 and heights[-1] == 80 and heights == sorted(heights)  # the climb, in order


@pytest.mark.timeout(20)
def test_state_runs_at_about_10_hz(sim, state_sock):
    with UdpClient(sim.addresses[1]) as client:
        assert client.ask("command") == "ok"
        sources = [state_sock.recvfrom(2048)[1] for _ in range(11)]
        assert set(sources) == {sim.addresses[1]}
    truths = [t for t in sim.edge.truths if t.id == "2"]
    span = truths[-1].t - truths[-6].t
    assert 0.35 < span < 0.75


@pytest.mark.timeout(20)
def test_garbage_gets_error_or_is_ignored_and_the_sim_keeps_answering(sim):
    with UdpClient(sim.addresses[0]) as client:
        assert client.ask("command") == "ok"
        assert client.ask(b"\xff\xfe\x00garbage") == "error"
        assert client.ask(b"bat\x00tery?") == "error"
        assert client.ask(b"", timeout=0.3) is None
        assert client.ask(b"   \r\n", timeout=0.3) is None
        assert client.ask(b"x" * 60000, timeout=0.3) is None
        assert client.ask("forward 9999") == "error"
        assert client.ask("flip " + "z" * 500) == "error"
        client.sock.settimeout(5.0)
        assert client.ask("battery?") == "100"


@pytest.mark.timeout(20)
def test_injected_faults_change_what_a_client_sees(sim, state_sock):
    with UdpClient(sim.addresses[0]) as client:
        assert client.ask("command") == "ok"
        sim.edge.inject(0, SimFaults(drop_replies=True))
        wait_until(lambda: sim.world.drones[0].faults.drop_replies == 1.0, 2.0)
        assert client.ask("battery?", timeout=0.5) is None
        sim.edge.inject(0, SimFaults(clear=True, state_stream=False))
        client.sock.settimeout(3.0)
        assert client.ask("battery?") == "100"
        state_sock.settimeout(0.4)
        while True:  # drain what was sent before the fault
            try:
                state_sock.recvfrom(2048)
            except TimeoutError:
                break
        sim.edge.inject(0, SimFaults(state_stream=True))
        state_sock.settimeout(3.0)
        assert state_sock.recvfrom(2048)[1] == sim.addresses[0]


def test_a_taken_address_is_a_clear_error():
    base = private_loopback_base()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind((base, 8889))
        server = UdpServer(World(["1"], WorldParams(), 0.0), [(base, 8889)], 50.0, 10.0)
        with pytest.raises(SimBindError, match="in use"):
            server.open()


@pytest.mark.timeout(20)
def test_latency_delays_replies_and_state(sim, state_sock):
    with UdpClient(sim.addresses[0]) as client:
        assert client.ask("command") == "ok"
        sim.edge.inject(0, SimFaults(latency_s=0.6))
        wait_until(lambda: sim.world.drones[0].faults.latency_s == 0.6, 2.0)
        sent = time.monotonic()
        assert client.ask("battery?") == "100"
        assert time.monotonic() - sent >= 0.55


@pytest.mark.timeout(20)
def test_a_fleets_state_datagrams_are_spread_over_the_period_not_sent_in_one_burst(state_sock):
    so_timestampns = 35  # Linux; kernel arrival stamps, so the test's own scheduling does not matter
    state_sock.setsockopt(socket.SOL_SOCKET, so_timestampns, 1)
    fleet = RunningSim(
        [str(n) for n in range(1, 11)], private_loopback_base(), 8889, state_sock.getsockname()[1]
    )
    try:
        with UdpClient(fleet.addresses[0]) as client:
            for address in fleet.addresses:
                client.drone = address
                assert client.ask("command") == "ok"
            stamps: list[float] = []
            sources = set()
            while len(stamps) < 60:
                _, ancdata, _, source = state_sock.recvmsg(2048, socket.CMSG_SPACE(16))
                sec, nsec = struct.unpack("qq", ancdata[0][2][:16])
                stamps.append(sec + nsec / 1e9)
                sources.add(source)
            gaps = sorted(b - a for a, b in zip(stamps[20:], stamps[21:]))
            assert sources == set(fleet.addresses)
            # about 10 ms apart, where a burst would be microseconds
            assert gaps[len(gaps) // 2] > 0.005, gaps
    finally:
        fleet.close()


@pytest.mark.timeout(20)
def test_truth_reports_each_commands_kernel_arrival_time_in_order(sim):
    with UdpClient(sim.addresses[0]) as client:
        before = time.time()
        assert client.ask("command") == "ok"
        client.send("rc 0 0 0 0")
        time.sleep(0.15)
        client.send("rc 0 0 0 1")
        after = time.time()

        def received() -> list:
            return [r for t in sim.edge.snapshot() if t.id == "1" for r in t.received]

        heard = wait_until(lambda: len(received()) >= 3 and received(), 3.0, what="3 commands in truth")
        assert [(r.seq, r.text) for r in heard] == [(1, "command"), (2, "rc 0 0 0 0"), (3, "rc 0 0 0 1")]
        assert before <= heard[0].t <= heard[1].t <= after
        assert heard[2].t - heard[1].t >= 0.15


@pytest.mark.timeout(20)
def test_a_read_answered_first_is_recorded_in_truth_and_a_cut_link_answers_none(sim):
    with UdpClient(sim.addresses[0]) as client:
        assert client.ask("command") == "ok"
        assert client.ask("battery?") == "100"
        assert client.ask("sn?") == "0TQSIM00000001"

        def received() -> list:
            return [(r.seq, r.text) for t in sim.edge.snapshot() if t.id == "1" for r in t.received]

        wait_until(lambda: len(received()) >= 3, 3.0, what="3 commands in truth")
        assert received() == [(1, "command"), (2, "battery?"), (3, "sn?")]
        sim.edge.inject(0, SimFaults(link_cut=True))
        wait_until(lambda: sim.world.drones[0].faults.link_cut, 2.0)
        assert client.ask("battery?", timeout=0.5) is None
        sim.edge.inject(0, SimFaults(link_cut=False))
        wait_until(lambda: not sim.world.drones[0].faults.link_cut, 2.0)
        assert client.ask("battery?") == "100"
        wait_until(lambda: len(received()) >= 4, 3.0, what="the read after the cut in truth")
        assert received()[3] == (4, "battery?")  # the read sent into the cut link was never taken in


@pytest.mark.timeout(20)
def test_a_hovering_fleet_keeps_its_physics_step_while_the_loop_sleeps_between_state_ticks(sim, monkeypatch):
    # With no task in the fleet the loop wakes only for state ticks; the steps it slept through must
    # still run, each at its own time, or drift, battery and the watchdog would run at another rate.
    with UdpClient(sim.addresses[0]) as client:
        assert client.ask("command") == "ok"
        assert client.ask("takeoff") == "ok"
        wait_until(lambda: not sim.world.busy and sim.edge.last("1").z > 0.7, 5.0, what="drone 1 hovering")
        times: list[float] = []
        step, step_many = sim.world.step, sim.world.step_many

        def recording_step(now: float) -> list:
            times.append(now)
            return step(now)

        def recording_step_many(at: list[float]) -> list:
            times.extend(at)
            return step_many(at)

        monkeypatch.setattr(sim.world, "step", recording_step)
        monkeypatch.setattr(sim.world, "step_many", recording_step_many)
        time.sleep(1.0)
    gaps = sorted(b - a for a, b in zip(times, times[1:]))
    period = 1.0 / 50.0
    assert len(times) > 40  # about 50 steps in the second, none merged into a longer one
    assert gaps[len(gaps) // 2] == pytest.approx(period, rel=0.2)
    assert sim.edge.last("1").flying and not sim.world.busy


@pytest.mark.timeout(20)
def test_a_read_to_a_hovering_drone_is_answered_before_the_late_physics_steps_run(state_sock, monkeypatch):
    # The steps a sleeping loop owes run when it wakes; a read must not wait for them: they would add
    # their cost to every `battery?` round trip. One drone: the loop sleeps a whole 100 ms state slot.
    sim = RunningSim(["1"], private_loopback_base(), 8889, state_sock.getsockname()[1])
    try:
        with UdpClient(sim.addresses[0]) as client:
            assert client.ask("command") == "ok"
            assert client.ask("takeoff") == "ok"
            wait_until(
                lambda: not sim.world.busy and sim.edge.last("1").z > 0.7, 5.0, what="drone 1 hovering"
            )
            order: list[str] = []
            select, step, step_many, read = (
                sim.server.selector.select,
                sim.world.step,
                sim.world.step_many,
                sim.world.read,
            )

            def recording_select(timeout: float | None = None) -> list:
                ready = select(timeout)
                order.append("wake")
                return ready

            def recording_step(now: float) -> list:
                order.append("step")
                return step(now)

            def recording_step_many(at: list[float]) -> list:
                order.extend("step" for _ in at)
                return step_many(at)

            def recording_read(index: int, name: str, *args: object) -> list:
                order.append(name)
                return read(index, name, *args)  # type: ignore[arg-type]

            monkeypatch.setattr(sim.server.selector, "select", recording_select)
            monkeypatch.setattr(sim.world, "step", recording_step)
            monkeypatch.setattr(sim.world, "step_many", recording_step_many)
            monkeypatch.setattr(sim.world, "read", recording_read)
            for _ in range(5):
                time.sleep(0.07)  # the loop sleeps between state ticks and owes its steps
                assert client.ask("battery?").isdigit()
    finally:
        sim.close()
    reads = [k for k, e in enumerate(order) if e == "battery?"]
    assert len(reads) == 5
    for k in reads:
        woke = max(j for j in range(k) if order[j] == "wake")
        assert "step" not in order[woke + 1 : k]  # answered first, the owed steps after it
    assert order.count("step") > 5  # the steps were owed, and ran
