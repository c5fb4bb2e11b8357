"""A flying drone on a bad link: reads whose replies are lost are retried, moves never (each flies once),
without a spurious landing; a stopped state
stream shows in the twin and in the driver's state age, and both recover when it returns; a low battery
shows in the twin and lands the drone at the critical level."""

from __future__ import annotations

import random
import time

import pytest

from common import sdk
from common.models import SimFaults
from tests.support import Probe, Stack, wait_until

SEED = 66  # sim --seed: its reply dice for drone 1 are random.Random("66/1")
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


def expected_outcomes(
    seed: int, drone_id: str, commands: list[str], tries: int = 3
) -> tuple[int, list[str], int]:
    """Replay the sim's dice, one roll per reply: (re-sends, the moves that fail, links lost) for `commands`.

    A read is re-sent until answered; a move is sent once, and when its reply is lost the driver's probe
    read (re-sent until answered) decides: answered, the move fails and the next command goes out.
    """
    dice = random.Random(f"{seed}/{drone_id}")
    retries = lost = 0
    failed: list[str] = []
    for text in commands:
        if not sdk.COMMANDS[text.split()[0]].repeatable:
            if dice.random() >= DROP:
                continue
            failed.append(text)
        for attempt in range(tries):
            if dice.random() >= DROP:
                break
            if attempt == tries - 1:
                lost += 1
            else:
                retries += 1
    return retries, failed, lost


@pytest.mark.timeout(90)
def test_lossy_replies_retry_reads_never_moves_a_stopped_state_stream_recovers_and_a_low_battery_lands(
    procs, router, zsession, tmp_path
):
    retries, failed_moves, lost = expected_outcomes(SEED, "1", COMMANDS)
    assert lost == 0 and retries >= 4 and len(failed_moves) >= 3, (
        "pick a seed whose dice retry reads often, lose some moves' replies, but never three probes in a row"
    )
    stack = Stack.start(
        procs,
        router,
        tmp=tmp_path,
        config={
            "driver": {"timeout_short_s": 0.6, "timeout_move_s": 1.5, "rotate_deg_s": 90.0},
            "twin": {"stale_after_s": 0.5},
        },
    )
    stack.service("sim", "--seed", str(SEED))
    stack.service("driver")
    stack.service("twin")
    watch = Probe(zsession)
    watch.take_off()

    # 30 % of the replies dropped, on the sim's seeded dice: the same replies are lost on every run.
    stack.fault_applied(SimFaults(drop_replies=DROP), probe=watch)  # before the first reply it may drop
    start = time.time()
    first = watch.last_truth()
    for text in COMMANDS:
        t0 = time.time()
        watch.put(text)
        watch.events.wait_for(
            lambda e: e.type in ("answered", "failed") and e.cmd == text and e.t >= t0, 10.0, f"`{text}` done"
        )
    watch.fault(SimFaults(clear=True))
    failed = watch.events_of("failed", start)
    assert [e.cmd for e in failed] == failed_moves
    assert all(e.reason and "not repeated, outcome unknown (the link is up)" in e.reason for e in failed)
    assert [e for e in watch.events_of("failsafe", start)] == []
    sent = [e.cmd for e in watch.events_of("sent", start)]
    assert "land" not in sent
    assert [t for t in sent if t in COMMANDS and not t.endswith("?")] == [
        t for t in COMMANDS if not t.endswith("?")
    ]
    assert len(watch.events_of("retried", start)) == retries
    # Each move flown once: the turns and climbs cancel out, so the drone is back where it started.
    last = watch.hover_after(time.time(), 5.0)
    assert abs(last.yaw - first.yaw) < 2.0 and abs(last.z - first.z) < 0.05, (first, last)
    assert all(s.flying for s in watch.truth.snapshot() if s.t >= start)
    status = watch.status()
    assert status is not None and status.link == "up" and status.flying

    # The state stream stops: the twin goes stale and the driver's state age grows; nothing lands.
    watch.fault(SimFaults(state_stream=False))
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
    watch.fault(SimFaults(state_stream=True))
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
    watch.fault(SimFaults(battery=9.0))
    wait_until(
        lambda: (p := watch.pose()) is not None and p.battery == 9, 3.0, interval=0.1, what="twin shows 9 %"
    )
    assert watch.status().battery == 9 and watch.last_truth().flying
    watch.fault(SimFaults(battery=4.0))
    low = time.time()
    watch.landed_after(low, 8.0)
    assert watch.pose().battery == 4
    assert [e.level for e in watch.events_of("battery", start)] == [9, 4]
    assert not stack.exited(), stack.exited()
    watch.close()
