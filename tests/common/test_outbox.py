"""common.outbox: order kept, a lone message at once, close messages in one burst, the rest drained on close."""

from __future__ import annotations

import threading
import time

from common.outbox import Outbox
from tests.support import wait_until

GAP = 0.5  # long beside a loaded machine's scheduling delays, so the checks below have room


class Recorder:
    """A publisher's stand-in: the time of each put and its payload."""

    def __init__(self) -> None:
        self.puts: list[tuple[float, bytes]] = []
        self.seen = threading.Event()

    def put(self, payload: bytes) -> None:
        self.puts.append((time.monotonic(), payload))
        self.seen.set()


def test_a_message_after_a_quiet_gap_goes_at_once():
    pub = Recorder()
    outbox = Outbox("test", burst_gap_s=10.0)
    try:
        sent = time.monotonic()
        outbox.put(pub, b"a")  # type: ignore[arg-type]
        assert pub.seen.wait(2.0)
        assert pub.puts[0][0] - sent < 1.0  # not held for the 10 s gap
    finally:
        outbox.close()


def test_messages_close_behind_a_burst_go_together_and_in_order():
    pub = Recorder()
    outbox = Outbox("test", burst_gap_s=GAP)
    try:
        outbox.put(pub, b"first")  # type: ignore[arg-type]
        assert pub.seen.wait(2.0)
        for k in range(5):
            outbox.put(pub, b"%d" % k)  # type: ignore[arg-type]
    finally:
        outbox.close()
    first, *rest = pub.puts
    assert [p for _, p in pub.puts] == [b"first", b"0", b"1", b"2", b"3", b"4"]
    assert rest[0][0] - first[0] >= GAP * 0.8  # held until the gap since the first burst was over
    assert rest[-1][0] - rest[0][0] < GAP / 2  # and then put one after another


def test_close_puts_what_is_queued_then_ends_the_thread():
    pub = Recorder()
    outbox = Outbox("test", burst_gap_s=GAP)
    for k in range(100):
        outbox.put(pub, b"%d" % k)  # type: ignore[arg-type]
    outbox.close()
    assert [p for _, p in pub.puts] == [b"%d" % k for k in range(100)]
    assert not outbox.thread.is_alive()


def test_an_urgent_message_goes_at_once_with_what_was_queued_before_it():
    pub = Recorder()
    outbox = Outbox("test", burst_gap_s=10.0)
    try:
        outbox.put(pub, b"first")  # type: ignore[arg-type]
        assert pub.seen.wait(2.0)
        pub.seen.clear()
        outbox.put(pub, b"frame")  # type: ignore[arg-type]
        sent = time.monotonic()
        outbox.put(pub, b"outcome", urgent=True)  # type: ignore[arg-type]
        wait_until(lambda: len(pub.puts) == 3, 2.0, what="the urgent put")
        assert pub.puts[-1][0] - sent < 1.0  # not held for the 10 s gap
        assert [p for _, p in pub.puts] == [b"first", b"frame", b"outcome"]
    finally:
        outbox.close()
