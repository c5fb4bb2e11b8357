"""A move is never sent twice, tick by tick: a late answer is probed with a read instead of repeating the move.

A real Tello loses its `ok` as often as the command, and by then it has flown:
a second `forward 500` would fly 5 m more. Only commands harmless to repeat
are re-sent.
"""

from __future__ import annotations

import pytest

from services.driver.safety import Limits
from tests.driver.harness import Harness

# One of each kind whose repeat changes where the drone is (or drops the link), with its timeout at the
# default limits (s). In a pad's frame the drone may start up to pad_reach_cm (1.5 m) away.
NOT_REPEATED = [
    ("up 20", 5.4),
    ("down 20", 5.4),
    ("left 20", 5.4),
    ("right 20", 5.4),
    ("forward 50", 6.0),
    ("back 50", 6.0),
    ("cw 90", 8.0),
    ("ccw 90", 8.0),
    ("flip l", 5.0),
    ("go 50 50 0 30", 7.4),
    ("curve 100 0 0 100 100 0 30", 18.3),
    ("go 100 0 0 50 m1", 10.0),
    ("curve 100 0 0 100 100 0 30 m2", 28.3),
    ("jump 100 0 80 50 90 m1 m2", 25.6),  # 128 cm + 2 reaches at 50 cm/s, and a full turn at 30 deg/s
]
# Commands harmless to repeat, with their timeout at the default limits (s).
REPEATED = [
    ("battery?", 1.0),
    ("speed?", 1.0),
    ("speed 50", 1.0),
    ("stop", 1.0),
    ("land", 10.0),
    ("mon", 1.0),
    ("moff", 1.0),
    ("mdirection 2", 1.0),
    ("setfps low", 1.0),
    ("setbitrate 2", 1.0),
    ("setresolution low", 1.0),
    ("downvision 0", 1.0),
]


@pytest.mark.parametrize(("text", "timeout"), NOT_REPEATED)
def test_a_move_whose_answer_is_lost_is_sent_once_and_an_answered_probe_goes_on_with_the_queue(
    text: str, timeout: float
) -> None:
    h = Harness.flying()
    t0 = h.now
    h.cmd(text, token="m")
    h.cmd("speed 50", token="next", wait=timeout + 0.05)
    assert h.texts(since=t0 - 1e-6) == [text, "battery?"]
    h.reply("80")  # the probe's answer: the link is up
    failed = h.of("failed")[-1]
    assert (failed.cmd, failed.token) == (text, "m")
    assert (
        failed.reason == f"no answer within {timeout:.1f} s; not repeated, outcome unknown (the link is up)"
    )
    h.advance(0.2)
    assert h.texts(since=t0 - 1e-6) == [text, "battery?", "speed 50"]
    h.reply("ok")
    assert h.of("answered")[-1].token == "next"
    assert h.safety.sched.link == "up" and h.safety.fs.flying and h.safety.fs.failsafe is None
    assert not h.of("retried") and not h.of("failsafe")
    assert h.safety.status(h.now).failed == 1 and h.safety.status(h.now).retried == 0


@pytest.mark.parametrize(("text", "timeout"), [("takeoff", 10.0), ("throwfly", 15.0)])
def test_a_takeoff_whose_answer_is_lost_is_not_sent_again(text: str, timeout: float) -> None:
    h = Harness()
    h.connect()
    t0 = h.now  # `command` went out at t0
    h.cmd(text, wait=timeout + 0.15)
    assert h.texts(since=t0) == [text, "battery?"]
    h.reply("80")
    assert h.of("failed")[-1].cmd == text
    h.state(h=80)  # the state says where it is: in the air
    assert h.safety.fs.flying
    h.advance(2.0)
    assert text not in h.texts(since=t0 + 0.1)


@pytest.mark.parametrize(("text", "timeout"), REPEATED)
def test_a_command_harmless_to_repeat_is_sent_tries_times(text: str, timeout: float) -> None:
    h = Harness.flying()
    t0 = h.now
    h.cmd(text, wait=3 * timeout + 0.2)
    assert h.texts(since=t0 - 1e-6)[:3] == [text] * 3
    assert [n.attempt for n in h.of("retried")] == [2, 3]
    assert h.safety.sched.link == "lost"


def test_move_and_probes_unanswered_lose_the_link_and_land() -> None:
    h = Harness.flying()
    t0 = h.now
    h.cmd("forward 50", token="m", wait=6.05 + 3 * 1.0)
    assert h.texts(since=t0 - 1e-6)[:4] == ["forward 50", "battery?", "battery?", "battery?"]
    failed = {n.cmd: n.reason for n in h.of("failed")}
    assert failed == {
        "forward 50": "no answer within 6.0 s; not repeated, outcome unknown (the link is lost)",
        "battery?": "no answer after 3 tries",
    }
    assert h.of("link")[-1].reason == "link_lost"
    assert (h.of("failsafe")[-1].action, h.of("failsafe")[-1].reason) == ("land", "link_lost")
    h.advance(0.2)
    assert h.last_sent() == "land"
    assert h.texts().count("forward 50") == 1


def test_a_land_while_probing_reports_the_move_and_lands() -> None:
    h = Harness.flying()
    h.cmd("forward 50", token="m", wait=6.15)
    assert h.last_sent() == "battery?"
    h.cmd("land", wait=0.1)
    assert h.last_sent() == "land"
    failed = {n.cmd: n.reason for n in h.of("failed")}
    assert (
        failed["forward 50"] == "no answer within 6.0 s; not repeated, outcome unknown (superseded by land)"
    )
    h.reply("ok")
    assert not h.safety.fs.flying
    assert h.texts().count("forward 50") == 1


def test_the_late_ok_of_the_move_is_not_the_probes_answer() -> None:
    h = Harness.flying()
    h.cmd("forward 50", wait=6.05)
    h.reply("ok")  # the move's answer, after its timeout: a read is answered with a value
    assert not h.of("failed")
    h.reply("80")
    assert "(the link is up)" in (h.of("failed")[-1].reason or "")


def test_the_probe_is_a_read_when_the_keepalive_is_an_rc() -> None:
    h = Harness.flying(Limits(keepalive_cmd="rc 0 0 0 0"))
    t0 = h.now
    h.cmd("cw 90", wait=8.05)
    assert h.texts(since=t0 - 1e-6) == ["cw 90", "battery?"]


def test_the_late_ok_of_a_move_given_up_on_is_not_the_next_moves_answer() -> None:
    h = Harness.flying()
    h.cmd("forward 50", token="first", wait=6.05)  # unanswered: the probe goes out
    h.reply("80")  # the link is up; forward 50 is given up on, and may still be flying
    h.cmd("forward 500", token="second", wait=0.2)
    h.cmd("cw 90", token="third")
    assert h.last_sent() == "forward 500"
    h.advance(1.8)
    h.reply("ok")  # forward 50's late ok: 5 m cannot have been flown in 2 s at 50 cm/s
    h.advance(0.2)
    assert h.last_sent() == "forward 500", "cw 90 must not go out while the drone flies 5 m"
    assert not [e for e in h.of("answered") if e.token == "second"]
    h.advance(8.0)
    h.reply("ok")  # forward 500's own
    assert [e.token for e in h.of("answered")][-1] == "second"
    h.advance(0.2)
    assert h.last_sent() == "cw 90"


def test_after_the_late_ok_has_come_the_next_quick_ok_is_the_moves_own() -> None:
    h = Harness.flying()
    h.cmd("forward 50", wait=6.05)
    h.reply("80")
    h.reply("ok")  # forward 50's late ok arrives while nothing is in flight
    h.cmd("forward 500", token="second", wait=0.2)
    h.advance(1.0)
    h.reply("ok")  # sooner than the drone could fly it, but no earlier ok is owed any more
    assert [e.token for e in h.of("answered")][-1] == "second"
