"""The outcome of a tokened command, read from the driver's event stream (common.outcome)."""

from __future__ import annotations

from common.models import Event
from common.outcome import OutcomeTracker


def ev(type_: str, **fields: object) -> Event:
    return Event(type=type_, id="1", t=0.0, **fields)  # type: ignore[arg-type]


def test_an_answer_ends_the_command_with_the_reply_and_steps_do_not() -> None:
    tr = OutcomeTracker()
    assert tr.feed(ev("accepted", cmd="battery?", token="a")) is None
    assert tr.feed(ev("sent", cmd="battery?", token="a", attempt=1)) is None
    assert tr.feed(ev("retried", cmd="battery?", token="a", attempt=2)) is None
    out = tr.feed(ev("answered", cmd="battery?", token="a", reply="87"))
    assert out is not None and out.ok and out.token == "a" and out.event.reply == "87"


def test_an_error_answer_is_a_failure_with_the_drones_words() -> None:
    out = OutcomeTracker().feed(ev("answered", cmd="forward 50", token=7, reply="error Motor stop"))
    assert out is not None and out.kind == "failed" and out.reason == "drone answered 'error Motor stop'"


def test_rc_ends_when_sent_because_the_drone_never_answers_it() -> None:
    tr = OutcomeTracker()
    assert tr.feed(ev("sent", cmd="forward 50", token="m")) is None
    out = tr.feed(ev("sent", cmd="rc 0 10 0 0", token="r"))
    assert out is not None and out.ok and out.token == "r"


def test_rejections_by_reason() -> None:
    tr = OutcomeTracker()
    kinds = {
        reason: tr.feed(ev("rejected", cmd="takeoff", token="t", reason=reason)).kind  # type: ignore[union-attr]
        for reason in (
            "queue full (32 commands waiting)",
            "link lost",
            "fail-safe landing in progress (idle)",
        )
    }
    assert kinds == {
        "queue full (32 commands waiting)": "rejected",
        "link lost": "link_lost",
        "fail-safe landing in progress (idle)": "failsafe",
    }


def test_failures_by_reason_including_a_move_whose_answer_was_lost() -> None:
    tr = OutcomeTracker()
    lost = tr.feed(ev("failed", cmd="battery?", token="a", reason="no answer after 3 tries"))
    unknown = tr.feed(ev("failed", cmd="forward 50", token="b", reason="not repeated, outcome unknown"))
    assert lost is not None and lost.kind == "link_lost"
    assert (
        unknown is not None and unknown.kind == "failed" and unknown.reason == "not repeated, outcome unknown"
    )


def test_commands_a_failsafe_discards_are_failsafe_until_the_driver_sends_again() -> None:
    tr = OutcomeTracker()
    tr.feed(ev("failsafe", action="land", reason="battery critical (4 %)"))
    queued = tr.feed(ev("failed", cmd="left 50", token="q", reason="superseded by land"))
    tr.feed(ev("sent", cmd="land", source="driver"))
    later = tr.feed(ev("failed", cmd="right 50", token="r", reason="superseded by land"))
    assert queued is not None and queued.kind == "failsafe"
    assert queued.reason == "superseded by land (fail-safe land: battery critical (4 %))"
    assert later is not None and later.kind == "failed"


def test_a_cancelled_failsafe_does_not_open_the_window() -> None:
    tr = OutcomeTracker()
    tr.feed(ev("failsafe", action="cancel", reason="controller returned"))
    out = tr.feed(ev("failed", cmd="left 50", token="q", reason="superseded by land"))
    assert out is not None and out.kind == "failed"


def test_untokened_events_end_nothing() -> None:
    tr = OutcomeTracker()
    assert tr.feed(ev("answered", cmd="battery?", reply="87", source="driver")) is None
    assert tr.feed(ev("battery", level=9, reason="low")) is None
