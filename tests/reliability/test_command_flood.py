"""1000 commands put in one second: pacing holds at the drone, the queue stays bounded and says so with
`rejected` events, every command is accounted for, memory stays bounded, and the driver keeps working."""

from __future__ import annotations

import json
import threading
import time

import pytest

from common import keys
from common.addressing import drone_address
from common.models import Event
from tests.support import BLOCK, FakeDrone, Probe, Stack, rss_mb, wait_until

PACING_S = 0.1
QUEUE_MAX = 32
COMMANDS = 1000
READS = ("battery?", "speed?", "time?")


def command(i: int) -> bytes:
    if i % 4 == 3:
        return json.dumps({"cmd": "rc", "args": [0, i % 100, 0, 0], "token": i, "source": "flood"}).encode()
    return json.dumps({"cmd": READS[i % 3], "token": i, "source": "flood"}).encode()


@pytest.mark.timeout(60)
def test_a_thousand_commands_in_one_second_are_paced_bounded_and_accounted_for(procs, router, zsession):
    stack = Stack.start(procs, router)
    drone = FakeDrone(drone_address(stack.sim_base, 1), drone_address(stack.local_base, 1))
    try:
        driver = stack.service(
            "driver", "--pacing", str(PACING_S), "--queue-max", str(QUEUE_MAX), "--land-wait", "0"
        )
        watch = Probe(zsession)
        wait_until(watch.link_up, 20.0, interval=0.2, what="driver link up")
        time.sleep(0.5)
        rss_before = rss_mb(driver.popen.pid)

        queues: list[int] = []
        polling = threading.Event()

        def poll_queue() -> None:
            while not polling.is_set():
                status = watch.status(timeout=0.5)
                if status is not None:
                    queues.append(status.queue)
                polling.wait(0.05)

        poller = threading.Thread(target=poll_queue, daemon=True)
        poller.start()
        first = len(drone.times())
        start = time.monotonic()
        for i in range(COMMANDS):
            delay = start + i / COMMANDS - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            zsession.put(keys.cmd("1"), command(i), congestion_control=BLOCK)
        put_s = time.monotonic() - start
        assert put_s < 1.5

        def outcomes() -> dict[int, Event] | None:
            seen = {
                int(e.token): e
                for e in watch.events.snapshot()  # type: ignore[arg-type]
                if e.type in ("accepted", "rejected") and e.source == "flood" and e.token is not None
            }
            return seen if len(seen) == COMMANDS else None

        seen = wait_until(
            outcomes, 15.0, interval=0.2, what=f"an accepted or rejected event for each of {COMMANDS}"
        )
        wait_until(
            lambda: (s := watch.status()) is not None and s.queue == 0,
            15.0,
            interval=0.2,
            what="queue drained",
        )
        polling.set()
        poller.join(2.0)

        rejected = [e for e in seen.values() if e.type == "rejected"]
        reads = [i for i in range(COMMANDS) if i % 4 != 3]
        assert (
            len(rejected) >= len(reads) - QUEUE_MAX - 30
        )  # what could be sent in that second, and the queue
        assert all(e.reason for e in rejected)
        assert any("queue" in str(e.reason) for e in rejected), {e.reason for e in rejected}
        # status `queue` counts what waits to be sent: the queue, plus the latest-wins rc and the urgent slot
        assert queues and QUEUE_MAX <= max(queues) <= QUEUE_MAX + 2, max(queues)

        times = drone.times()[first:]  # kernel receive stamps: the wire, not the test's scheduling
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert len(times) > 20 and min(gaps) >= PACING_S - 0.01, sorted(gaps)[:5]

        def answered() -> set[int]:
            return {
                int(e.token)
                for e in watch.events.snapshot()  # type: ignore[arg-type]
                if e.type == "answered" and e.source == "flood" and e.token is not None
            }

        accepted_reads = {i for i, e in seen.items() if e.type == "accepted" and i % 4 != 3}
        # The queue shows empty while its last read is still in flight: that read's answer comes after.
        wait_until(lambda: answered() >= accepted_reads, 5.0, interval=0.1, what="the last read answered")
        assert answered() == accepted_reads  # every read the driver took was sent and answered

        rss_after = rss_mb(driver.popen.pid)
        assert rss_after - rss_before < 20.0, (rss_before, rss_after)
        assert driver.alive()
        t0 = time.time()
        watch.put("battery?")
        watch.answered("battery?", t0, 5.0)
        print(
            f"put {COMMANDS} in {put_s:.2f} s; {len(rejected)} rejected; max queue {max(queues)}; "
            f"{len(times)} datagrams, min gap {min(gaps) * 1000:.1f} ms; RSS {rss_before:.1f} -> {rss_after:.1f} MB"
        )
        watch.close()
    finally:
        drone.close()
