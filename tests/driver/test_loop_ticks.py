"""The I/O loop ticks a drone's core every tick_s only while that core has work in hand.

A fleet's settled cores (link up, nothing queued or in flight) wait for the
slow cadence of the state datagrams, whatever one busy drone of the fleet
does: ticking them all with it made a large fleet's cost grow with every
keepalive in flight.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable

import pytest

from common.addressing import drone_address
from services.driver.config import DriverConfig
from services.driver.loop import Drone, Effects, IoLoop
from services.driver.safety import Action
from tests.support import FakeDrone, private_loopback_base, wait_until

IDS = [str(i) for i in range(1, 6)]


class _Edge:
    """No Zenoh: the loop's events and frames are dropped."""

    def apply(self, drone: Drone, out: Effects) -> None:
        pass

    def router_up(self) -> bool | None:
        return None


def _counted(ticks: Counter[str], drone_id: str, tick: Callable[[float], list[Action]]) -> Callable:
    def counted(now: float) -> list[Action]:
        ticks[drone_id] += 1
        return tick(now)

    return counted


@pytest.mark.timeout(30)
def test_one_busy_drone_of_a_fleet_is_ticked_often_and_the_settled_ones_only_with_their_state() -> None:
    sim, local = private_loopback_base(), private_loopback_base()
    fakes = [FakeDrone(drone_address(sim, int(i)), drone_address(local, int(i))) for i in IDS]
    loop = IoLoop(DriverConfig(drone_ip=[sim], local_ip=[local], keepalive_s=14.0), IDS, _Edge())
    ticks: Counter[str] = Counter()
    for drone in loop.drones.values():
        drone.safety.tick = _counted(ticks, drone.id, drone.safety.tick)  # type: ignore[method-assign]
    stop = threading.Event()
    thread = threading.Thread(target=loop.run, args=(stop,), daemon=True)
    thread.start()
    try:
        wait_until(
            lambda: all(loop.status(d).link == "up" for d in loop.drones.values()), 10.0, what="links up"
        )
        time.sleep(0.3)  # the first ticks after the links came up find every core settled
        ticks.clear()
        loop.command("tello/1/cmd", b"forward 100")  # never answered by a fake drone: in flight for 5 s
        time.sleep(1.0)
        seen = dict(ticks)
        assert fakes[0].texts().count("forward 100") == 1
        settled = [seen.get(i, 0) for i in IDS[1:]]
        assert min(settled) >= 1, seen  # their timers still run
        assert seen["1"] >= 3 * max(settled), seen
    finally:
        stop.set()
        thread.join(10.0)
        loop.close()
        for fake in fakes:
            fake.close()
