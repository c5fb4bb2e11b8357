"""Which liveliness tokens are alive now: a liveliness query decides, a liveliness subscriber's history
says when to ask again.

Neither of zenoh 1.10's two views is to be trusted alone:
- The query comes back short now and then. Against a router holding ten
  drivers' tokens, on a quiet machine, 2549 of 390373 queries asked back to
  back (0.65 %) came back empty and 261 (0.07 %) short of a token; CI once
  saw `Fleet()` miss drone 1 that way.
- The history came complete in 1500 of 1500 tries, within 1.4 ms, but it
  has no end marker, and it can hold a token that is gone: a session that
  declares and undeclares liveliness subscribers, as every call here does,
  now and then keeps a token undeclared between two of them and replays it
  in every later history (1 in 400 tries under load, 15 Dec; a fresh
  session's history and the query both left it out, and it stayed until the
  session closed). Taken as true, that kept a gone token alive in a CI run.

So a token is alive when a query names it. One the history names and the
query does not is asked for again, up to REQUERIES times: a query that
came back short names it the next time, a replayed ghost never does. The
history is taken once it has been quiet for `settle` seconds, as it comes
without an end marker.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

log = logging.getLogger(__name__)

# How long the history must be quiet before the answer stands: 14 times its slowest delivery seen.
SETTLE_S = 0.02
# Queries more for a token the history names and a query did not: four short answers in a row, at the
# rate measured (0.72 %) and if they are independent, come less than once in 1e8.
REQUERIES = 3


def alive_keys(session: zenoh.Session, key: str, timeout: float, settle: float = SETTLE_S) -> set[str]:
    """The keys of the liveliness tokens alive on `key` (a key expression, wildcards allowed)."""
    seen: set[str] = set()
    gone: set[str] = set()
    changed = threading.Condition()
    last_change = time.monotonic()

    def on_token(sample: zenoh.Sample) -> None:
        nonlocal last_change
        name = str(sample.key_expr)
        with changed:
            if sample.kind == zenoh.SampleKind.PUT:
                seen.add(name)
                gone.discard(name)
            else:
                seen.discard(name)
                gone.add(name)
            last_change = time.monotonic()
            changed.notify_all()

    def query() -> set[str]:
        replies = session.liveliness().get(key, timeout=timeout)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    subscriber = session.liveliness().declare_subscriber(key, on_token, history=True)
    try:
        answered = query()
        with changed:
            while (quiet := time.monotonic() - last_change) < settle:
                changed.wait(settle - quiet)
        for _ in range(REQUERIES):
            with changed:
                doubtful = seen - answered
            if not doubtful:
                break
            answered |= query()
        with changed:
            ghosts = seen - answered
            alive = answered - gone
        if ghosts:
            log.debug(
                "liveliness: %s in the history but in no answer: taken as gone", ", ".join(sorted(ghosts))
            )
        return alive
    finally:
        subscriber.undeclare()


def is_alive(session: zenoh.Session, key: str, timeout: float) -> bool:
    """Whether the liveliness token `key` (a concrete key) is alive."""
    return key in alive_keys(session, key, timeout)
