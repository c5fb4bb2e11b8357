"""Services started before the router exists wait for it without spinning, then connect by themselves."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
import zenoh

from common import keys
from tests.support import Probe, Stack, client_config, cpu_seconds, free_tcp_port, start_router, wait_until

WINDOW_S = 2.0
IDLE_SHARE = 0.1  # of one core, over the window: waiting is not a busy loop

SERVICES = ("sim", "driver", "twin", "rrn")  # the stack these tests start


@pytest.mark.timeout(60)
def test_services_started_before_the_router_wait_quietly_and_connect_when_it_comes(procs, tmp_path):
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    stack = Stack.start(procs, endpoint, tmp=tmp_path)
    started = [stack.service("sim"), stack.service("driver"), stack.service("twin"), stack.service("rrn")]

    samples: list[dict[str, float]] = []

    def settled() -> dict[str, float] | None:
        samples.append({p.name: cpu_seconds(p.popen.pid) for p in started})
        per_sample = int(WINDOW_S / 0.5)
        if len(samples) <= per_sample:
            return None
        used = {name: samples[-1][name] - samples[-1 - per_sample][name] for name in samples[-1]}
        return used if all(u <= IDLE_SHARE * WINDOW_S for u in used.values()) else None

    # Past their imports, each waits for the router at a small fraction of a core.
    used = wait_until(settled, 20.0, interval=0.5, what=f"CPU use below {IDLE_SHARE:.0%} (a busy loop?)")
    assert not stack.exited(), stack.exited()
    assert len(samples) * 0.5 >= WINDOW_S  # they did wait, and were measured waiting
    print(f"CPU s per {WINDOW_S} s while waiting for the router: {used}")

    start_router(procs, port)
    up = time.monotonic()
    with zenoh.open(client_config(endpoint)) as session:
        watch = Probe(session)
        expected = {keys.alive(stack.drone_id, s) for s in SERVICES}
        wait_until(lambda: expected <= watch.tokens(), 10.0, interval=0.1, what=f"tokens {sorted(expected)}")
        assert time.monotonic() - up < 5.0
        pose = wait_until(
            watch.fresh_pose, 10.0, interval=0.2, what="a fresh pose: state flows sim -> driver -> twin"
        )
        assert pose.z == pytest.approx(0.0, abs=0.05)
        t0 = time.time()
        watch.put("battery?")
        watch.answered("battery?", t0, 5.0)
        assert watch.rrn_status() is not None
        watch.close()
    assert not stack.exited(), stack.exited()


@pytest.mark.timeout(90)
def test_a_service_waiting_for_the_router_stops_cleanly_on_sigterm(procs, tmp_path):
    """Ctrl-C or a supervisor's SIGTERM must stop a service even before it ever reached a router."""
    stack = Stack.start(procs, f"tcp/127.0.0.1:{free_tcp_port()}", tmp=tmp_path)
    waiting = [stack.service("sim"), stack.service("driver"), stack.service("twin"), stack.service("rrn")]
    # Each says so once its first attempt fails: by then it is past its imports and its signal
    # handlers are set (a fixed sleep sent SIGTERM to a process still importing on a loaded machine).
    for proc in waiting:
        wait_until(
            lambda p=proc: "no Zenoh router yet" in p.log(), 60.0, what=f"{proc.name} waiting for the router"
        )
    assert not stack.exited(), stack.exited()
    for proc in waiting:
        proc.signal(signal.SIGTERM)
    deadline = time.monotonic() + 5.0
    codes = {}
    for proc in waiting:
        try:
            codes[proc.name] = proc.popen.wait(max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            codes[proc.name] = "still running 5 s after SIGTERM"
            proc.signal(signal.SIGKILL)  # a teardown SIGTERM would be ignored as well
            proc.popen.wait(5)
    assert codes == {p.name: 0 for p in waiting}
