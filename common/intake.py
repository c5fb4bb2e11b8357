"""A fleet's streams taken in batches on one thread, and what they cause published at each batch's end.

A subscriber callback has a thread take the GIL for every sample (Zenoh's
receiving thread, or zenoh-python's thread per subscriber), and a process
that then publishes from a thread of its own has two Python threads
contending for the GIL at the fleet's rate. Here the receiving thread only
pushes samples into Zenoh's own FIFO channel, without Python, and one
thread of this process's own takes what has come, handles it, and puts what
the batch produced in one burst (a put in a burst costs Zenoh a fraction of
a put alone: bench/put_cost.py). For a 200-drone twin this cut its CPU by
about a fifth (docs/performance.md).

One subscription and one channel, so samples are handled in the order they
came over the link, whatever their keys. Each key it brings is declared to
the session the first time it comes (common.session.declare_keyexprs says
why): also the keys of drones another process serves, which a wildcard
brings as well.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import zenoh

from common.session import put_quietly

log = logging.getLogger(__name__)

# A batch's first sample waits at most this many others' handling (about 80 us each in a loaded twin)
# before what it caused is published.
MAX_BATCH = 64
# Keys declared at most; a publisher making up keys without end gets its samples routed the slow way.
MAX_KNOWN_KEYS = 20_000
# Samples the channel holds: 1.6 s of a 1000-drone fleet's state. It counts samples, not bytes, and a
# fleet twin's subscription brings camera frames too (about 10 kB each), so not more.
CAPACITY = 16_384


class BatchIntake:
    """Subscribes to `key` and hands every sample, with its key, to `handle` on a thread of its own, in
    arrival order.

    A sample whose `handle` raises is logged and the next one handled. What
    `handle` publishes through `put` goes out when the batch it belongs to is
    done. The channel holds `capacity` samples: when the thread falls that far
    behind, Zenoh waits (the publishers' congestion control decides what that
    costs them) rather than dropping any.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        handle: Callable[[str, zenoh.Sample], None],
        name: str,
        capacity: int = CAPACITY,
        max_batch: int = MAX_BATCH,
    ):
        self._handle = handle
        self._name = name
        self._max_batch = max_batch
        self._batch_puts: list[tuple[zenoh.Publisher, bytes]] = []
        self._session = session
        self._known: dict[str, zenoh.KeyExpr] = {}
        self._subscriber = session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))
        self._thread = threading.Thread(
            target=self._run, args=(self._subscriber.handler,), name=f"{name}-intake", daemon=True
        )
        self._thread.start()

    def put(self, pub: zenoh.Publisher, payload: bytes) -> None:
        """Put `payload` at the end of the batch when `handle` calls this; at once from any other thread."""
        if threading.current_thread() is self._thread:
            self._batch_puts.append((pub, payload))
        else:
            put_quietly(pub, payload)

    def close(self, timeout: float = 2.0) -> None:
        """Undeclare the subscriber (which closes the channel and so ends the thread) and wait for it."""
        self._subscriber.undeclare()
        self._thread.join(timeout)
        for key in self._known.values():
            self._session.undeclare(key)
        self._known.clear()

    def _run(self, channel: zenoh.handlers.Handler[zenoh.Sample]) -> None:
        closed = False
        while not closed:
            try:
                sample: zenoh.Sample | None = channel.recv()
            except zenoh.ZError:
                return  # undeclared: the channel is closed and empty
            handled = 0
            while sample is not None:
                key = str(sample.key_expr)
                self._know(key)
                try:
                    self._handle(key, sample)
                except Exception:
                    log.exception("%s: a sample on %s failed", self._name, key)
                handled += 1
                sample = None
                if handled < self._max_batch:
                    try:
                        sample = channel.try_recv()
                    except zenoh.ZError:  # closed while this batch ran: its puts still go out
                        closed = True
            puts, self._batch_puts = self._batch_puts, []
            for pub, payload in puts:
                put_quietly(pub, payload)

    def _know(self, key: str) -> None:
        if key not in self._known and len(self._known) < MAX_KNOWN_KEYS:
            try:
                self._known[key] = self._session.declare_keyexpr(key)
            except zenoh.ZError as exc:  # the session closing
                log.debug("key %s not declared: %s", key, exc)
