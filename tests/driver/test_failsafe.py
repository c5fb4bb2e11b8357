"""The driver's fail-safes, tick by tick: error answers, battery, deadman, router loss, idle, keepalive, stop."""

from __future__ import annotations

from services.driver.safety import Limits
from tests.driver.harness import Harness


def test_error_answer_to_a_flight_command_lands() -> None:
    h = Harness.flying()
    h.cmd("forward 50", wait=0.2)
    h.reply("error")
    h.advance(0.2)
    assert h.last_sent() == "land"
    fs = h.of("failsafe")[-1]
    assert (fs.action, fs.reason) == ("land", "error answer to forward 50")
    assert h.cmd("forward 50")[0].type == "rejected"  # no new moves while the fail-safe lands


def test_error_answer_on_the_ground_does_not_land() -> None:
    h = Harness()
    h.connect()
    h.cmd("forward 50", wait=0.2)
    h.reply("error Not flying")
    h.advance(0.5)
    assert "land" not in h.texts()
    assert h.of("failed")[-1].reason == "drone answered 'error Not flying'"


def test_error_answer_to_land_lands_again() -> None:
    h = Harness.flying(Limits(land_repeat_s=1.0))
    h.cmd("forward 50", wait=0.2)
    h.reply("error")
    h.advance(0.2)
    h.reply("error")  # to the land
    h.advance(1.2)
    assert h.texts(since=h.now - 1.2) == ["land"]


def test_battery_warns_once_per_level_and_lands_when_critical() -> None:
    h = Harness.flying()
    for _ in range(5):
        h.state(h=80, bat=9)
    h.state(h=80, bat=10)
    h.state(h=80, bat=9)
    assert [n.level for n in h.of("battery")] == [9]
    assert not h.of("failsafe")
    h.state(h=80, bat=4)
    assert [(n.level, n.reason) for n in h.of("battery")] == [(9, "low"), (4, "critical")]
    h.advance(0.2)
    assert h.last_sent() == "land"
    assert h.of("failsafe")[-1].reason == "battery critical (4 %)"


def test_deadman_hovers_at_once_then_lands_after_grace() -> None:
    h = Harness.flying(Limits(grace_s=5.0), pilot="teleop")
    h.answer_until_quiet(1.0)
    h.controllers()
    assert h.of("failsafe")[-1].action == "hover"
    h.advance(0.11)
    assert h.last_sent() == "stop"
    h.reply("ok")
    h.answer_until_quiet(4.7)
    assert "land" not in h.texts()
    h.answer_until_quiet(0.5)
    assert "land" in h.texts()
    assert h.of("failsafe")[-1].reason == "controller lost for 5 s"


def test_a_pilot_who_lands_and_leaves_is_not_overridden_by_the_deadman() -> None:
    h = Harness.flying(Limits(grace_s=5.0), pilot="teleop")
    h.answer_until_quiet(1.0)
    h.cmd("land", wait=0.11)
    assert h.last_sent() == "land"
    h.controllers()
    h.advance(0.5)
    assert h.last_sent() == "land"
    assert not [n for n in h.of("failed") if n.cmd == "land"]


def test_controller_return_within_grace_cancels_landing() -> None:
    h = Harness.flying(Limits(grace_s=5.0), pilot="teleop")
    h.controllers()
    h.answer_until_quiet(3.0)
    h.controllers("teleop")
    assert h.of("failsafe")[-1].action == "cancel"
    h.answer_until_quiet(5.0)
    assert "land" not in h.texts()


def test_router_loss_counts_as_controller_loss() -> None:
    h = Harness.flying(Limits(grace_s=5.0))
    h.take(h.safety.set_router(False, h.now))
    assert (h.of("failsafe")[-1].action, h.of("failsafe")[-1].reason) == ("hover", "router lost")
    h.answer_until_quiet(6.0)
    assert "land" in h.texts()


def test_router_restart_within_grace_does_not_land() -> None:
    h = Harness.flying(Limits(grace_s=5.0), pilot="teleop")
    h.controllers()  # tokens vanish within ms of the router's death
    h.take(h.safety.set_router(False, h.now))
    h.answer_until_quiet(2.0)
    h.take(h.safety.set_router(True, h.now))
    h.answer_until_quiet(1.0)
    h.controllers("teleop")  # about 1 s after the router is back
    h.answer_until_quiet(5.0)
    assert "land" not in h.texts()
    assert h.of("failsafe")[-1].action == "cancel"


def test_idle_policy_hovers_then_lands() -> None:
    h = Harness.flying(Limits(idle_limit_s=10.0, grace_s=2.0))
    h.answer_until_quiet(9.8)
    assert "stop" not in h.texts()
    h.answer_until_quiet(0.5)
    assert "stop" in h.texts()
    assert h.of("failsafe")[-1].action == "hover"
    h.answer_until_quiet(2.1)
    assert h.last_sent() == "land" or "land" in h.texts(since=h.now - 0.5)
    assert h.of("failsafe")[-1].reason == "idle for 10 s"


def test_idle_counts_from_the_end_of_the_last_command_not_its_arrival() -> None:
    h = Harness.flying(Limits(idle_limit_s=10.0, grace_s=2.0, move_speed_cm_s=10.0))
    t0 = h.now
    h.cmd("forward 300")  # 30 s at 10 cm/s, longer than the idle limit
    h.cmd("back 300")
    h.advance(31.0)
    h.reply("ok")
    h.advance(29.0)  # back 300 in flight, 29 s after the last command arrived
    assert "stop" not in h.texts(since=t0) and not h.of("failsafe")
    assert h.last_sent() == "back 300"
    h.reply("ok")
    h.answer_until_quiet(9.5)
    assert "stop" not in h.texts(since=t0)
    h.answer_until_quiet(1.0)  # now 10 s after back 300 ended
    assert h.of("failsafe")[-1].action == "hover"


def test_a_command_during_the_idle_hover_cancels_the_landing() -> None:
    h = Harness.flying(Limits(idle_limit_s=10.0, grace_s=2.0))
    h.answer_until_quiet(10.5)
    h.cmd("up 30")
    h.answer_until_quiet(3.0)
    assert "land" not in h.texts()


def test_idle_policy_does_not_apply_with_a_controller() -> None:
    h = Harness.flying(Limits(idle_limit_s=10.0, grace_s=2.0), pilot="rrn")
    h.answer_until_quiet(20.0)
    assert "stop" not in h.texts() and "land" not in h.texts()


def test_keepalive_keeps_the_drone_watchdog_away() -> None:
    h = Harness.flying(Limits(keepalive_s=5.0), pilot="teleop")
    h.answer_until_quiet(30.0)
    times = [t for t, _ in h.sent]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert max(gaps) < 5.1
    assert h.texts(since=h.now - 30.0).count("battery?") >= 5
    assert h.safety.fs.flying


def test_clean_stop_lands_first() -> None:
    h = Harness.flying(Limits(land_wait_s=10.0))
    h.take(h.safety.begin_stop(h.now))
    h.advance(0.2)
    assert h.last_sent() == "land"
    assert not h.safety.stop_done(h.now)
    h.reply("ok")
    assert h.safety.stop_done(h.now)


def test_clean_stop_wait_is_bounded() -> None:
    h = Harness.flying(Limits(land_wait_s=3.0))
    h.take(h.safety.begin_stop(h.now))
    h.advance(2.9)
    assert not h.safety.stop_done(h.now)
    h.advance(0.2)
    assert h.safety.stop_done(h.now)


def test_drone_landed_by_itself_is_seen_in_the_state() -> None:
    h = Harness.flying()
    h.state(h=0)
    assert not h.safety.fs.flying


def test_router_loss_after_the_tokens_vanished_is_named_as_the_cause() -> None:
    h = Harness.flying(Limits(grace_s=5.0), pilot="teleop")
    h.controllers()
    h.take(h.safety.set_router(False, h.now))
    h.answer_until_quiet(5.5)
    assert [n.reason for n in h.of("failsafe") if n.action == "land"] == ["router lost for 5 s"]


def test_no_takeoff_on_a_critical_battery() -> None:
    h = Harness()
    h.connect()
    h.state(h=0, bat=3)
    assert h.cmd("takeoff")[0].reason == "battery critical (3 %): no takeoff"


def test_takeoff_refused_in_the_air_does_not_land() -> None:
    h = Harness.flying()
    h.cmd("takeoff", wait=0.2)
    h.reply("error already flying")
    h.advance(0.5)
    assert h.safety.fs.flying
    assert "land" not in h.texts()


def test_error_answer_to_a_users_land_lands_again() -> None:
    h = Harness.flying(Limits(land_repeat_s=1.0))
    h.cmd("land", wait=0.2)
    h.reply("error")
    assert h.of("failsafe")[-1].reason == "error answer to land"
    h.advance(1.2)
    assert h.texts(since=h.now - 1.2) == ["land"]


def test_a_nonsense_battery_answer_is_ignored() -> None:
    h = Harness()
    h.connect()
    h.state(bat=50)
    h.cmd("battery?", wait=0.2)
    h.reply("inf")
    assert h.safety.fs.battery == 50
