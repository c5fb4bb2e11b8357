"""Which liveliness tokens are alive now: a liveliness subscriber's history and a liveliness query, together.

Zenoh 1.10's liveliness query alone is not to be trusted. Against a router
holding ten drivers' tokens, on a quiet machine, 2549 of 390373 queries
asked back to back (0.65 %) came back empty and 261 (0.07 %) came back
short of a token; CI once saw `Fleet()` miss drone 1 that way. A liveliness
subscriber's history came complete in 1500 of 1500 tries, within 1.4 ms,
but it has no end marker. Their union as soon as the query ended missed a
token once in 20000 tries (an empty answer, the history at 8 of 10). So
the answer is the union taken once the query has ended and the history has
been quiet for `settle` seconds: no miss in 4000 tries, where bare queries
alternated with them missed twice (15 Dec, a throwaway loop against
tello-router).
"""

from __future__ import annotations

import threading
import time

import zenoh

# How long the history must be quiet before the answer stands: 14 times its slowest delivery seen.
SETTLE_S = 0.02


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

    subscriber = session.liveliness().declare_subscriber(key, on_token, history=True)
    try:
        answered = {
            str(r.ok.key_expr) for r in session.liveliness().get(key, timeout=timeout) if r.ok is not None
        }
        with changed:
            while (quiet := time.monotonic() - last_change) < settle:
                changed.wait(settle - quiet)
            return (answered | seen) - gone
    finally:
        subscriber.undeclare()


def is_alive(session: zenoh.Session, key: str, timeout: float) -> bool:
    """Whether the liveliness token `key` (a concrete key) is alive."""
    return key in alive_keys(session, key, timeout)
