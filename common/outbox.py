"""Publishing on a thread of its own, in bursts when messages come close together.

A put on its own costs Zenoh far more than one of a burst: it wakes the
link's transmit task for one message (bench/put_cost.py, 2000 puts a
second: 43 us of the process's CPU a put alone, 17 in bursts of five, 11 of
ten). A fleet's streams come as many small puts spread over the period, so
once a burst has gone out, what comes within `burst_gap_s` waits to go out
with the next one. A message that comes after a quiet gap (one drone's
stream) goes at once, and so does an urgent one (an event: a command's
outcome is waited for) with everything queued before it: bursts only ever
form in a stream at a fleet's rate.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time

import zenoh

from common.session import put_quietly

log = logging.getLogger(__name__)

# A fleet's pose lag grows by at most this (its goal is 100 ms); a lone drone's frames, 100 ms apart,
# wait only when one comes within it of an event.
BURST_GAP_S = 0.002


_Item = tuple[zenoh.Publisher, bytes, bool]  # a publisher, its payload, whether it is urgent


class Outbox:
    """Puts encoded messages on their publishers in order, from one thread of its own.

    Bounded: when the publisher falls `maxsize` messages behind, new messages
    are dropped and counted. A SimpleQueue (no Python-level condition
    variable) keeps the hand-over cheap: every state frame passes here.
    """

    def __init__(self, name: str, maxsize: int = 20000, burst_gap_s: float = BURST_GAP_S):
        self.maxsize = maxsize
        self.burst_gap_s = burst_gap_s
        self.queue: queue.SimpleQueue[_Item | None] = queue.SimpleQueue()
        self.dropped = 0
        self._urgent = threading.Event()  # ends a wait for the gap: an urgent message came behind it
        self.thread = threading.Thread(target=self._run, name=f"{name}-publish", daemon=True)
        self.thread.start()

    def put(self, pub: zenoh.Publisher, payload: bytes, urgent: bool = False) -> None:
        """Queue `payload` for `pub`; `urgent` puts it, and what is queued before it, without waiting."""
        if self.queue.qsize() >= self.maxsize:
            self.dropped += 1
            if self.dropped == 1 or self.dropped % 1000 == 0:
                log.warning("Zenoh is not keeping up: %d message(s) dropped", self.dropped)
            return
        self.queue.put((pub, payload, urgent))
        if urgent:
            self._urgent.set()

    def _run(self) -> None:
        last_burst = -math.inf
        while (item := self.queue.get()) is not None:
            wait = last_burst + self.burst_gap_s - time.monotonic()
            if wait > 0 and not item[2]:  # a burst just went: the messages close behind it join the next
                self._urgent.wait(wait)
            self._urgent.clear()  # the urgent message it was set for is queued: it goes in this burst
            last_burst = time.monotonic()
            if not self._put_all(item):
                return

    def _put_all(self, item: _Item | None) -> bool:
        """Put `item` and everything queued behind it; False when the end marker came among them."""
        while item is not None:
            pub, payload, _ = item
            put_quietly(pub, payload)
            try:
                item = self.queue.get_nowait()
            except queue.Empty:
                return True
        return False

    def close(self, timeout: float = 2.0) -> None:
        """Publish what is queued (into the still open session), then end the thread."""
        self.queue.put(None)
        self.thread.join(timeout)
