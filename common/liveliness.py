"""Which liveliness tokens are alive now: what queries name, asked again for what a kept subscriber holds.

Zenoh 1.10's two views of the tokens both err, each in its own way, and a
liveliness subscriber with history makes the queries err too (throwaway
loops against tello-router, 15 Dec, ten tokens of another session):
- Queries on a session without liveliness subscribers came back complete
  in 50000 of 50000 tries, quiet or with both cores busy, and in 300 of 300
  fresh sessions.
- A subscriber with history on one token's key, declared on the asking
  session and kept, made queries miss that token: 52 of 3000 queries once,
  131 of 5000 with both cores busy, and in streaks (three queries in a row
  all missed it 74 times in 5000). That fits the CI run in which `Fleet()`
  listed drones 2-10 of 10: a `Drone` holds such a subscriber.
- A subscriber with history declared before each query and undeclared
  after it, as this module's previous version did for the union of both
  views, made 103 of 1000 queries come back empty. Its history, in turn,
  now and then replayed a token that was gone: one undeclared between two
  such subscribers stayed in every later history of the session (1 in 7 to
  1 in 400 rounds), and CI saw a gone token alive for 10 s that way.
- Even a subscriber kept declared can end up holding a token that is gone:
  declared while the token lived and undeclared a moment later, it missed
  the undeclaration (once in 600 rounds with both cores busy); the queries,
  the asking one's and a fresh session's, left the token out.
- A query's misses of a token come in streaks when asked back to back (up
  to 18 in a row), but not when asked 5 ms apart (never more than 2 in a row
  in 3000).

So a token is alive when a query names it, and the subscriber says when to
ask again. The first question about a key declares a subscriber with
history for it, kept until its session closes. A token it holds that the
query left out is asked for again, RECHECKS times at most, RECHECK_GAP_S
apart: a query that missed a live token names it the next time, while a
token gone is never named. The history has no end marker, so it is taken
once it has been quiet for `settle` seconds.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

log = logging.getLogger(__name__)

# How long the history must be quiet before the first answer stands: 14 times its slowest delivery seen.
SETTLE_S = 0.02
# Asking again for a token the subscriber holds and the queries left out: asked 5 ms apart, a live token
# was never missed more than twice in a row in 3000 queries; a gone token costs the 50 ms each question.
RECHECKS = 5
RECHECK_GAP_S = 0.01


class _Watch:
    """The tokens alive on one key, as a liveliness subscriber kept declared hears them come and go."""

    def __init__(self, session: zenoh.Session, key: str):
        self.session = session
        self.alive: set[str] = set()
        self.changed = threading.Condition()
        self.last_change = time.monotonic()
        self.settled = False
        # Never undeclared here: it lives as long as its session, whose close undeclares it.
        self._subscriber = session.liveliness().declare_subscriber(key, self._on_token, history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)
        with self.changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
            else:
                self.alive.discard(name)
            self.last_change = time.monotonic()
            self.changed.notify_all()

    def current(self, settle: float) -> set[str]:
        """What the subscriber holds, once its history has been quiet for `settle` (on the first call)."""
        with self.changed:
            while not self.settled and (quiet := time.monotonic() - self.last_change) < settle:
                self.changed.wait(settle - quiet)
            self.settled = True
            return set(self.alive)


_watches: dict[tuple[str, str], _Watch] = {}  # by (session id, key)
_watches_lock = threading.Lock()


def _watch(session: zenoh.Session, key: str) -> _Watch:
    with _watches_lock:
        found = _watches.get((str(session.info.zid()), key))
        if found is None:
            for gone in [k for k, w in _watches.items() if w.session.is_closed()]:
                del _watches[gone]
            found = _watches[(str(session.info.zid()), key)] = _Watch(session, key)
        return found


def alive_keys(session: zenoh.Session, key: str, timeout: float, settle: float = SETTLE_S) -> set[str]:
    """The keys of the liveliness tokens alive on `key` (a key expression, wildcards allowed)."""
    watch = _watch(session, key)

    def query() -> set[str]:
        replies = session.liveliness().get(key, timeout=timeout)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    named = query()
    doubtful = watch.current(settle) - named
    for _ in range(RECHECKS):
        if not doubtful:
            break
        time.sleep(RECHECK_GAP_S)
        again = query()
        named |= again
        doubtful -= again
    if doubtful:
        log.debug(
            "liveliness: %s held by the subscriber, named by no query: gone", ", ".join(sorted(doubtful))
        )
    return named


def is_alive(session: zenoh.Session, key: str, timeout: float) -> bool:
    """Whether the liveliness token `key` (a concrete key) is alive."""
    return key in alive_keys(session, key, timeout)
