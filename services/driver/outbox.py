"""Publishing on its own thread, so that a stalled router never stalls the drones' safety loop."""

from __future__ import annotations

import logging
import queue
import threading

import zenoh

log = logging.getLogger(__name__)


class Outbox:
    """Puts encoded messages on their publishers in order, from one thread of its own.

    Bounded: when the publisher falls `maxsize` messages behind, new messages
    are dropped and counted. A SimpleQueue (no Python-level condition
    variable) keeps the hand-over cheap: every state frame passes here.
    """

    def __init__(self, maxsize: int = 20000):
        self.maxsize = maxsize
        self.queue: queue.SimpleQueue[tuple[zenoh.Publisher, bytes] | None] = queue.SimpleQueue()
        self.dropped = 0
        self.thread = threading.Thread(target=self._run, name="zenoh-publish", daemon=True)
        self.thread.start()

    def put(self, pub: zenoh.Publisher, payload: bytes) -> None:
        if self.queue.qsize() >= self.maxsize:
            self.dropped += 1
            if self.dropped == 1 or self.dropped % 1000 == 0:
                log.warning("Zenoh is not keeping up: %d message(s) dropped", self.dropped)
            return
        self.queue.put((pub, payload))

    def _run(self) -> None:
        while (item := self.queue.get()) is not None:
            pub, payload = item
            try:
                pub.put(payload)
            except zenoh.ZError as exc:
                log.debug("not published: %s", exc)

    def close(self, timeout: float = 2.0) -> None:
        """Publish what is queued (into the still open session), then end the thread."""
        self.queue.put(None)
        self.thread.join(timeout)
