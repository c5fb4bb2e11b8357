"""A flying drone on a bad link: lossy replies are retried without a spurious landing; a stopped state
stream shows in the twin and in the driver's state age, and both recover when it returns; a low battery
shows in the twin and lands the drone at the critical level."""

from __future__ import annotations

import random
import time

import pytest

from tests.reliability.stack import Stack, Watch
from tests.support import wait_until

SEED = 53  # sim --seed: its reply dice for drone 1 are random.Random("53/1")
DROP = 0.3
COMMANDS = [
    "battery?",
    "cw 20",
    "speed?",
    "ccw 20",
    "up 20",
    "battery?",
    "down 20",
    "time?",
    "cw 20",
    "ccw 20",
    "battery?",
    "speed?",
]


def expected_retries(seed: int, drone_id: str, commands: int, tries: int = 3) -> tuple[int, int]:
    """Replay the sim's dice: (retries, commands that would fail) for `commands` answered commands in a row."""
    dice = random.Random(f"{seed}/{drone_id}")
    retries = failed = 0
    for _ in range(commands):
        for attempt in range(tries):
            if dice.random() >= DROP:
                break
            if attempt == tries - 1:
                failed += 1
            else:
                retries += 1
    return retries, failed


@pytest.mark.timeout(90)
def test_lossy_replies_are_retried_a_stopped_state_stream_recovers_and_a_low_battery_shows_and_lands(
    procs, router, zsession, tmp_path
):
    retries, failures = expected_retries(SEED, "1", len(COMMANDS))
    assert failures == 0 and retries >= 4, "pick a seed whose dice retry often but never fail three times"
    stack = Stack(
        procs,
        router,
        tmp_path,
        {
            "driver": {"timeout_short_s": 0.6, "timeout_move_s": 1.5, "rotate_deg_s": 90.0},
            "twin": {"stale_after_s": 0.5},
        },
    )
    stack.sim("--seed", str(SEED))
    stack.driver()
    stack.twin()
    watch = Watch(zsession)
    watch.take_off()

    # 30 % of the replies dropped, on the sim's seeded dice: the same replies are lost on every run.
    watch.fault(drop_replies=DROP)
    time.sleep(0.5)
    start = time.time()
    for text in COMMANDS:
        t0 = time.time()
        watch.put(text)
        watch.answered(text, t0, 10.0)
    watch.fault(clear=True)
    assert [e.cmd for e in watch.events_of("failed", start)] == []
    assert [e for e in watch.events_of("failsafe", start)] == []
    assert "land" not in [e.cmd for e in watch.events_of("sent", start)]
    assert len(watch.events_of("retried", start)) == retries
    assert all(s.flying for s in watch.truth.snapshot() if s.t >= start)
    status = watch.status()
    assert status is not None and status.link == "up" and status.flying

    # The state stream stops: the twin goes stale and the driver's state age grows; nothing lands.
    watch.fault(state_stream=False)
    cut = time.time()
    stale = watch.events.wait_for(lambda e: e.type == "stale" and e.t > cut, 3.0, "twin stale")
    assert stale.t - cut < 0.5 + 0.1 + 0.2 + 0.3  # threshold + check period + one frame + delivery
    ages = []
    for _ in range(3):
        time.sleep(0.6)
        status = watch.status()
        assert status is not None and status.state_age is not None
        ages.append(status.state_age)
    assert ages == sorted(ages) and ages[-1] - ages[0] > 0.8 and ages[-1] > 1.5, ages
    watch.fault(state_stream=True)
    back = time.time()
    watch.events.wait_for(lambda e: e.type == "fresh" and e.t > back, 3.0, "twin fresh again")
    wait_until(
        lambda: (s := watch.status()) is not None and s.state_age is not None and s.state_age < 0.5,
        3.0,
        interval=0.1,
        what="driver state age small again",
    )
    wait_until(watch.fresh_pose, 3.0, interval=0.1, what="a fresh pose")
    assert watch.last_truth().flying

    # The battery runs low: the twin's pose and the driver's status show it; at the critical level it lands.
    watch.fault(battery=9.0)
    wait_until(
        lambda: (p := watch.pose()) is not None and p.battery == 9, 3.0, interval=0.1, what="twin shows 9 %"
    )
    assert watch.status().battery == 9 and watch.last_truth().flying
    watch.fault(battery=4.0)
    low = time.time()
    watch.landed_after(low, 8.0)
    assert watch.pose().battery == 4
    assert [e.level for e in watch.events_of("battery", start)] == [9, 4]
    assert not stack.exited(), stack.exited()
    watch.close()
