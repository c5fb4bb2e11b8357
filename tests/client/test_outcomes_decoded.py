"""The link decodes only the events that can end a waited call (OutcomeTracker.passes), and that loses no outcome.

Every stream here is fed twice: whole to one tracker, as a plain subscriber
would, and through `passes` first to another, as DroneLink does. The waited
calls must end the same way in both, whatever the order of steps, fail-safes
and other callers' events.
"""

from __future__ import annotations

import random

from common.models import Event
from common.outcome import Outcome, OutcomeTracker

WAITED = {"a", "b", 7}


def ev(type_: str, **kw: object) -> Event:
    return Event(type=type_, id="1", t=0.0, **kw)  # type: ignore[arg-type]


def fed_whole(events: list[Event]) -> list[Outcome]:
    tracker = OutcomeTracker()
    return [o for e in events if (o := tracker.feed(e)) is not None and o.token in WAITED]


def fed_as_the_link_does(events: list[Event]) -> tuple[list[Outcome], int]:
    tracker = OutcomeTracker()
    out, decoded = [], 0
    for e in events:
        if tracker.passes(e.type, e.cmd, e.token in WAITED):
            continue
        decoded += 1
        o = tracker.feed(e)
        if o is not None and o.token in WAITED:
            out.append(o)
    return out, decoded


def test_a_read_decodes_only_its_answer() -> None:
    events = [
        ev("accepted", cmd="battery?", token="a"),
        ev("sent", cmd="battery?", token="a", attempt=1),
        ev("retried", cmd="battery?", token="a", attempt=2),
        ev("answered", cmd="battery?", token="a", reply="87"),
    ]
    out, decoded = fed_as_the_link_does(events)
    assert out == fed_whole(events) and [o.kind for o in out] == ["done"] and decoded == 1


def test_other_callers_events_are_not_decoded_but_still_close_a_failsafe_window() -> None:
    events = [
        ev("failsafe", action="land", reason="battery critical (4 %)"),
        ev("failed", cmd="left 50", token="other", reason="superseded by land"),
        ev("sent", cmd="land", source="driver"),  # the window closes here
        ev("failed", cmd="right 50", token="a", reason="superseded by land"),
        ev("failsafe", action="hover", reason="controller lost"),
        ev("accepted", cmd="cw 90", token="other"),  # and here
        ev("failed", cmd="up 50", token="b", reason="not repeated, outcome unknown"),
    ]
    out, decoded = fed_as_the_link_does(events)
    assert out == fed_whole(events)
    assert [o.kind for o in out] == ["failed", "failed"] and decoded == 4


def test_an_rc_ends_on_its_sent_event() -> None:
    events = [ev("sent", cmd="rc 0 10 0 0", token=7), ev("sent", cmd="forward 50", token="a")]
    out, _ = fed_as_the_link_does(events)
    assert out == fed_whole(events) and [(o.token, o.kind) for o in out] == [(7, "done")]


def test_any_stream_ends_the_waited_calls_as_feeding_every_event_does() -> None:
    rng = random.Random(14)
    tokens: list[str | int | None] = ["a", "b", 7, "other", 8, None]
    shapes = [
        lambda t: ev("accepted", cmd="forward 50", token=t),
        lambda t: ev("sent", cmd="forward 50", token=t),
        lambda t: ev("sent", cmd="rc 0 0 0 0", token=t),
        lambda t: ev("sent", cmd="land", token=t),
        lambda t: ev("retried", cmd="battery?", token=t, attempt=2),
        lambda t: ev("answered", cmd="battery?", token=t, reply="87"),
        lambda t: ev("answered", cmd="forward 50", token=t, reply="error Motor stop"),
        lambda t: ev("rejected", cmd="takeoff", token=t, reason="fail-safe landing in progress (battery)"),
        lambda t: ev("rejected", cmd="takeoff", token=t, reason="link lost"),
        lambda t: ev("rejected", cmd="wifi a b", token=t, reason="wifi is not forwarded"),
        lambda t: ev("failed", cmd="left 50", token=t, reason="superseded by land"),
        lambda t: ev("failed", cmd="battery?", token=t, reason="no answer after 3 tries"),
        lambda t: ev("failsafe", action=rng.choice(["hover", "land", "cancel"]), reason="why"),
        lambda t: ev("battery", level=9, reason="low"),
    ]
    for _ in range(500):
        events = [rng.choice(shapes)(rng.choice(tokens)) for _ in range(rng.randint(1, 30))]
        assert fed_as_the_link_does(events)[0] == fed_whole(events), events
