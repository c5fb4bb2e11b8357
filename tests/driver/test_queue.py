"""The driver's command queue, tick by tick: pacing, one in flight, priorities, rc, retries of reads."""

from __future__ import annotations

from common.models import Event
from services.driver.safety import Limits, Send
from tests.driver.harness import Harness


def test_command_is_resent_until_answered_then_link_up() -> None:
    h = Harness()
    h.advance(3.5)
    assert h.texts() == ["command"] * 4  # at 0, 1, 2, 3 s: the drone may start after the driver
    assert h.safety.sched.link == "connecting"
    h.reply("ok")
    assert h.safety.sched.link == "up"
    assert [n.state for n in h.of("link")] == ["up"]


def test_commands_wait_for_the_link() -> None:
    h = Harness()
    h.cmd("takeoff", wait=0.5)
    assert h.texts() == ["command"]
    h.reply("ok")
    h.advance(0.2)
    assert h.texts() == ["command", "takeoff"]


def test_pacing_gaps_between_datagrams() -> None:
    h = Harness()
    h.connect()
    for _ in range(20):
        h.cmd("speed 50")
    h.answer_until_quiet(4.0)
    times = [t for t, text in h.sent if text == "speed 50"]
    assert len(times) == 20
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert min(gaps) >= 0.1 - 1e-6


def test_one_answered_command_in_flight() -> None:
    h = Harness.flying()
    t0 = h.now
    h.cmd("forward 50")
    h.cmd("cw 90", wait=2.0)
    assert h.texts(since=t0 - 1e-6) == ["forward 50"]
    h.reply("ok")
    h.advance(0.2)
    assert h.last_sent() == "cw 90"


def test_land_jumps_the_queue() -> None:
    h = Harness.flying()
    for d in (50, 60, 70):
        h.cmd(f"forward {d}")
    h.advance(0.2)
    assert h.last_sent() == "forward 50"
    h.cmd("land", token="L", wait=0.2)
    assert h.last_sent() == "land"
    failed = {n.cmd: n.reason for n in h.of("failed")}
    assert failed == {
        "forward 50": "superseded by land",
        "forward 60": "superseded by land",
        "forward 70": "superseded by land",
    }
    h.advance(2.0)
    assert "forward 60" not in h.texts()


def test_stop_supersedes_a_long_move() -> None:
    h = Harness.flying()
    h.cmd("forward 500", wait=0.5)
    h.cmd("stop", wait=0.2)
    assert h.last_sent() == "stop"
    assert h.of("failed")[-1].reason == "superseded by stop"


def test_emergency_is_sent_at_once() -> None:
    h = Harness.flying()
    h.cmd("forward 50", wait=0.11)
    assert h.last_sent() == "forward 50"
    actions = h.cmd("emergency")  # within the pacing interval of the move
    assert Send("emergency") in actions
    assert not h.safety.fs.flying


def test_rc_is_latest_wins() -> None:
    h = Harness.flying()
    h.advance(0.2)
    for k in range(50):
        h.cmd(f"rc 0 {k} 0 0")
    h.advance(0.3)
    rcs = [t for t in h.texts() if t.startswith("rc")]
    assert rcs == ["rc 0 0 0 0", "rc 0 49 0 0"]  # the first takes the free slot at once, the newest the next
    assert len([n for n in h.of("failed") if n.reason == "replaced by a newer rc"]) == 48


def test_rc_never_waits_behind_a_long_move() -> None:
    h = Harness.flying()
    h.cmd("forward 500", wait=0.2)
    h.cmd("rc 10 0 0 0", wait=0.2)
    assert h.last_sent() == "rc 10 0 0 0"
    assert h.safety.sched.inflight is not None and h.safety.sched.inflight.name == "forward"


def test_queue_bound_rejects_with_a_reason() -> None:
    h = Harness.flying(Limits(queue_max=3))
    results = [h.cmd(f"forward {20 + k}") for k in range(5)]
    h.advance(0.2)
    assert h.last_sent() == "forward 20"
    # forward 20 goes out at once, 21-23 fill the queue, so the 5th finds it full
    rejected = h.of("rejected")
    assert [n.cmd for n in rejected] == ["forward 24"]
    assert all("queue full" in (n.reason or "") for n in rejected)
    assert results[4][0].type == "rejected"
    assert h.safety.rejected == 1


def test_three_tries_then_link_lost_and_land() -> None:
    h = Harness.flying(Limits(timeout_short_s=1.0))
    t0 = h.now
    h.cmd("battery?", token=7, wait=3.5)
    assert h.texts(since=t0 - 1e-6).count("battery?") == 3
    assert [n.attempt for n in h.of("retried")] == [2, 3]
    assert h.of("failed")[-1].reason == "no answer after 3 tries"
    assert h.of("failed")[-1].token == 7
    assert [n.reason for n in h.of("link")] == ["drone answered command", "link_lost"]
    assert h.safety.sched.link == "lost"
    assert h.of("failsafe")[-1].action == "land"
    assert h.of("failsafe")[-1].reason == "link_lost"
    t_lost = h.now
    for _ in range(30):  # state keeps coming: keep landing every land_repeat_s
        h.advance(0.1)
        h.state(h=80)
    lands = h.texts(since=t_lost - 0.6).count("land")
    assert lands >= 3
    h.state(h=0)
    h.advance(2.0)
    assert "land" not in h.texts(since=h.now - 1.9)
    assert "command" in h.texts(since=h.now - 1.9)  # reconnecting on the ground
    assert h.safety.status(h.now).link == "lost"
    assert h.cmd("takeoff")[0].type == "rejected"


def test_timeout_depends_on_the_kind_of_command() -> None:
    h = Harness.flying()
    t0 = h.now
    h.cmd("forward 500")
    h.advance(14.9)  # 5 s base + 500 cm at 50 cm/s: the answer is awaited for 15 s
    assert h.texts(since=t0 - 1e-6) == ["forward 500"]
    assert not h.of("failed")
    h.advance(0.2)
    assert h.texts(since=t0 - 1e-6) == ["forward 500", "battery?"]  # a probe, never the move again


def test_late_answer_of_a_superseded_read_is_not_the_land_answer() -> None:
    h = Harness.flying()
    h.advance(5.5)
    assert h.last_sent() == "battery?"  # keepalive in flight
    h.cmd("land", wait=0.2)
    assert h.last_sent() == "land"
    h.reply("80")  # the read's answer arrives late
    assert h.safety.fs.flying
    h.reply("ok")
    assert not h.safety.fs.flying


def test_a_continuous_rc_stream_does_not_starve_queued_commands() -> None:
    h = Harness.flying()
    h.cmd("cw 90")
    for k in range(20):  # teleop streams sticks at 20 Hz
        h.cmd(f"rc 0 {k % 2 * 10} 0 0", wait=0.05)
    assert "cw 90" in h.texts()
    assert sum(t.startswith("rc") for t in h.texts()) >= 4


def test_a_move_queued_behind_a_speed_waits_as_long_as_it_flies_at_that_speed() -> None:
    h = Harness.flying()
    t0 = h.now
    h.cmd("speed 10")
    h.cmd("forward 300")  # 30 s at 10 cm/s; queued while 50 cm/s was still in force
    h.cmd("cw 90")
    h.advance(0.05)
    assert h.last_sent() == "speed 10"
    h.reply("ok")
    h.advance(0.2)
    assert h.last_sent() == "forward 300"
    h.advance(34.0)  # 5 s base + 30 s of flight: still awaited
    assert h.texts(since=t0 - 1e-6) == ["speed 10", "forward 300"]
    assert not h.of("failed")
    h.reply("ok")
    h.advance(0.2)
    assert h.last_sent() == "cw 90"


def test_a_land_while_the_link_is_lost_ends_at_once_and_the_driver_goes_on_landing() -> None:
    h = Harness.flying(Limits(timeout_short_s=1.0))
    h.cmd("battery?", wait=3.5)
    assert h.safety.sched.link == "lost"
    out = h.cmd("land", token="userland")
    ended = [e for e in out if isinstance(e, Event) and e.token == "userland"]
    assert [e.type for e in ended] == ["rejected"]
    assert (ended[0].reason or "").startswith("link lost: the driver lands the drone itself")
    t = h.now
    for _ in range(20):
        h.advance(0.1)
        h.state(h=80)
    assert h.texts(since=t).count("land") >= 2  # its own landings, every land_repeat_s
    h.reply("ok")  # the drone answers again: the user's land must not go out now, long after
    h.advance(0.5)
    assert not [e for e in h.of("sent") if e.token == "userland"]


def test_a_land_waiting_to_go_out_when_the_link_is_lost_ends_failed() -> None:
    h = Harness.flying(Limits(timeout_short_s=1.0, pacing_s=0.1))
    h.cmd("battery?", wait=2.95)  # its third try is out: the link is lost at 3.0 s
    h.safety.sched.last_send = h.now  # a datagram just went: the land waits for the next pacing slot
    h.cmd("land", token="late")
    h.advance(0.2)
    ends = [e for e in h.notes if e.token == "late" and e.type in ("failed", "answered", "rejected")]
    assert h.safety.sched.link == "lost" and [e.type for e in ends] == ["failed"]


def test_an_emergency_while_the_link_is_lost_goes_out_its_tries_then_ends() -> None:
    h = Harness.flying(Limits(timeout_short_s=1.0))
    h.cmd("battery?", wait=3.5)
    assert h.safety.sched.link == "lost"
    t = h.now
    h.cmd("emergency", token="e")
    h.advance(4.0)
    assert h.texts(since=t - 1e-6).count("emergency") == 3
    ends = [e for e in h.notes if e.token == "e" and e.type in ("failed", "answered")]
    assert [e.type for e in ends] == ["failed"] and (ends[0].reason or "").startswith("link lost")


def test_a_command_waiting_for_a_drone_that_never_answered_command_ends_after_the_drivers_tries() -> None:
    h = Harness(Limits(connect_retry_s=1.0, tries=3))
    h.cmd("takeoff", token="t")
    h.advance(2.9)
    assert not [e for e in h.notes if e.token == "t" and e.type == "failed"]
    h.advance(0.2)
    failed = [e for e in h.notes if e.token == "t" and e.type == "failed"]
    assert failed and "has not answered `command` for 3 s" in (failed[0].reason or "")
    h.reply("ok")  # the drone answers at last: the takeoff must not go out now
    h.advance(0.5)
    assert "takeoff" not in h.texts()
