"""The SDK state machine: validation, replies, busy handling, the drone's own safety rules, faults."""

from __future__ import annotations

import pytest

from common.models import SimFaults
from tests.sim.helpers import Clocked


@pytest.mark.parametrize(
    "text",
    [
        "forward 10",
        "forward 501",
        "cw 0",
        "cw 361",
        "speed 5",
        "rc 0 0 0 101",
        "flip x",
        "go 10 10 10 50",
        "forward",
        "forward fifty",
        "jump 3",
        "keepalive",
        "FORWARD 50 50",
    ],
)
def test_out_of_range_wrong_and_unknown_commands_get_error(text):
    sim = Clocked().airborne()
    assert sim.send(text) == ["error"]
    sim.run(2.0)
    assert sim.truth().x == 0.0 and sim.truth().yaw == 0.0


@pytest.mark.parametrize("text", ["forward 50", "cw 90", "land", "stop", "flip l", "go 50 0 0 50"])
def test_motion_while_landed_is_an_error(text):
    sim = Clocked()
    sim.send("command")
    assert sim.send(text) == ["error Motor stop"]
    sim.run(1.0)
    assert sim.truth().z == 0.0


def test_rc_while_landed_is_ignored_without_reply():
    sim = Clocked()
    assert sim.send("rc 0 100 0 0") == []
    sim.run(1.0)
    assert sim.truth().x == 0.0 and not sim.truth().flying


def test_takeoff_while_flying_is_an_error():
    sim = Clocked().airborne()
    assert sim.send("takeoff")[0].startswith("error")


def test_nothing_but_command_is_answered_before_sdk_mode():
    sim = Clocked()
    assert sim.send("battery?") == [] and sim.send("takeoff") == []
    assert sim.world.read(0, "battery?", ("127.0.0.1", 9000)) == []  # the short way of reads too
    assert sim.send("command") == ["ok"]
    assert sim.send("battery?") == ["100"]


def test_reads_answer_values_as_real_drones():
    sim = Clocked()
    sim.send("command")
    assert sim.send("battery?") == ["100"]
    assert sim.send("speed?") == ["100.0"]
    assert sim.send("time?") == ["0s"]
    assert sim.send("speed 40") == ["ok"]
    assert sim.send("speed?") == ["40.0"]
    assert sim.send("sdk?")[0].isdigit() and sim.send("wifi?")[0].isdigit()
    assert sim.send("sn?")[0]


def test_a_move_is_answered_only_when_finished():
    sim = Clocked().airborne()
    assert sim.send("forward 100") == []
    assert sim.run(0.5) == []
    assert sim.run(2.0) == ["ok"]


def test_commands_during_a_move_are_busy_and_rc_is_ignored():
    sim = Clocked().airborne()
    sim.send("forward 100")
    sim.run(0.3)
    assert sim.send("battery?") == ["error busy"]
    assert sim.send("cw 90") == ["error busy"]
    assert sim.send("rc 100 0 0 0") == []
    assert sim.run(2.0) == ["ok"]
    assert sim.truth().y == pytest.approx(0.0, abs=1e-6) and sim.truth().yaw == 0.0


def test_land_interrupts_a_move_and_is_answered_on_the_ground():
    sim = Clocked().airborne()
    sim.send("forward 300")
    sim.run(0.5)
    assert sim.send("land") == []
    assert sim.run(5.0) == ["ok"]  # the land's answer; the move gets none
    assert sim.truth().z == 0.0 and not sim.truth().flying


def test_flip_is_a_short_move_that_ends_where_it_began():
    sim = Clocked().airborne()
    elapsed = sim.until_reply("flip f")
    assert 0.5 < elapsed < 2.0
    assert (sim.truth().x, sim.truth().z) == pytest.approx((0.0, 0.8), abs=1e-6)


def test_no_command_for_15_s_lands_by_itself():
    sim = Clocked().airborne()
    sim.run(14.5)
    assert sim.truth().flying
    sim.run(4.0)
    assert not sim.truth().flying and sim.truth().z == 0.0


def test_any_command_resets_the_watchdog():
    sim = Clocked().airborne()
    for _ in range(3):
        sim.run(10.0)
        sim.send("battery?")
    assert sim.truth().flying


def test_empty_battery_lands_and_refuses_takeoff():
    sim = Clocked().airborne()
    sim.world.drones[0].apply_faults(SimFaults(battery=0.5))
    sim.run(4.0)
    assert not sim.truth().flying and sim.truth().z == 0.0
    assert sim.send("takeoff")[0].startswith("error")


def test_battery_drains_time_counts_and_motors_warm_up_while_flying():
    sim = Clocked().airborne()
    before = sim.world.states()[0]
    for _ in range(10):
        sim.send("battery?")
        sim.run(10.0)
    after = sim.world.states()[0]
    assert after["time"] >= 100 and before["time"] <= 2
    assert after["bat"] <= before["bat"] - 10  # 12 min on a full battery: ~14 % in 100 s
    assert after["templ"] > before["templ"] + 5
    assert sim.send("time?") == [f"{int(after['time'])}s"]


def test_dropped_replies_return_after_clear():
    sim = Clocked()
    drone = sim.world.drones[0]
    drone.apply_faults(SimFaults(drop_replies=1.0))
    assert sim.send("command") == [] and sim.send("battery?") == []
    drone.apply_faults(SimFaults(clear=True))
    assert sim.send("battery?") == ["100"]


def test_reply_drop_probability_uses_the_seeded_dice():
    def pattern(seed: int) -> list[bool]:
        sim = Clocked(seed=seed)
        sim.send("command")
        sim.world.drones[0].apply_faults(SimFaults(drop_replies=0.5))
        return [bool(sim.send("battery?")) for _ in range(40)]

    a = pattern(3)
    assert a == pattern(3)
    assert 5 < sum(a) < 35


def test_error_replies_fault_refuses_flight_commands_only():
    sim = Clocked().airborne()
    sim.world.drones[0].apply_faults(SimFaults(error_replies=True))
    assert sim.send("forward 50") == ["error"]
    assert sim.send("battery?") == ["100"]
    sim.world.drones[0].apply_faults(SimFaults(error_replies=False))
    assert sim.until_reply("forward 50") > 0


def test_reply_delay_and_latency_add_up():
    sim = Clocked()
    sim.send("command")
    sim.world.drones[0].apply_faults(SimFaults(reply_delay_s=0.5, latency_s=0.25))
    out = sim.world.handle(0, "battery?", ("127.0.0.1", 1), sim.now)
    assert [r.delay for r in out] == [0.75]


def test_link_cut_ignores_commands_so_the_watchdog_lands():
    sim = Clocked().airborne()
    sim.world.drones[0].apply_faults(SimFaults(link_cut=True))
    for _ in range(20):
        assert sim.send("forward 50") == []
        sim.run(1.0)
    assert not sim.truth().flying and sim.truth().x == 0.0


def test_two_drones_fly_independently():
    sim = Clocked(ids=["1", "2"])
    sim.send("command", 0)
    sim.send("command", 1)
    sim.until_reply("takeoff", index=1)
    sim.until_reply("forward 50", index=1)
    one, two = sim.world.truths(sim.now)
    assert not one.flying and one.x == 0.0
    assert two.flying and two.x == pytest.approx(0.5, abs=0.01)


def test_the_watchdog_waits_for_a_long_move_to_finish():
    sim = Clocked().airborne()
    sim.send("speed 10")
    elapsed = sim.until_reply("forward 200", limit=40.0)
    assert elapsed > 15.0
    assert sim.truth().flying and sim.truth().x == pytest.approx(2.0, abs=0.01)
    sim.run(14.0)
    assert sim.truth().flying  # the timer started when the move ended
    sim.run(4.0)
    assert not sim.truth().flying


def test_fault_payloads_are_json_msgpack_or_the_word_clear():
    import msgpack

    from common import codec
    from services.sim.node import decode_faults

    assert decode_faults(b"clear").clear
    assert decode_faults(b'{"drop_replies": 0.25}').drop_replies == 0.25
    assert decode_faults(msgpack.packb({"drift": [0.1, 0.0]})).drift == (0.1, 0.0)
    for bad in (b'{"drop_replies": 2}', b'{"nonsense": 1}', b"\xc1", b"[1, 2]"):
        with pytest.raises(codec.DecodeError):
            decode_faults(bad)


@pytest.mark.parametrize(
    "text", ["mon", "moff", "mdirection 1", "setfps low", "setbitrate 3", "setresolution low", "downvision 1"]
)
def test_settings_of_sdk_2_and_3_are_answered_ok(text):
    sim = Clocked(mission_pad=True)  # a Tello EDU
    sim.send("command")
    assert sim.send(text) == ["ok"]


def test_motoron_spins_up_on_the_ground_only():
    sim = Clocked()
    sim.send("command")
    assert sim.send("motoron") == ["ok"] and sim.world.drones[0].motors_idle
    assert sim.send("motoroff") == ["ok"] and not sim.world.drones[0].motors_idle
    sim.airborne()
    assert sim.send("motoron") == ["error already flying"]


def test_throwfly_takes_off_as_if_thrown():
    sim = Clocked()
    sim.send("command")
    sim.until_reply("throwfly")
    assert sim.truth().flying and sim.truth().z > 0.5


def test_a_reboot_answers_then_leaves_sdk_mode_until_the_next_command():
    sim = Clocked()
    sim.send("command")
    assert sim.world.drones[0].state_addr is not None
    assert sim.send("reboot") == ["ok"]
    assert sim.world.drones[0].state_addr is None  # no state until the next `command`
    assert sim.send("battery?") == []
    sim.airborne()
    assert sim.send("reboot") == ["error already flying"]


def test_ap_makes_an_edu_leave_for_the_other_network_and_a_plain_tello_refuses_it():
    edu = Clocked(mission_pad=True)
    edu.send("command")
    assert edu.send("ap fleet secret") == ["OK,drone will reboot in 3s"]
    assert edu.send("command") == [] and edu.send("battery?") == []  # gone from this address
    plain = Clocked()
    plain.send("command")
    assert plain.send("ap fleet secret") == ["error"]
    assert plain.send("battery?") == ["100"]


def test_each_truth_lists_the_commands_received_since_the_previous_one_in_order():
    sim = Clocked().airborne()
    sim.truth()  # hands over command and takeoff
    sim.send("rc 0 10 0 0")
    sim.send("forward 1000")  # out of range: received all the same
    sim.run(0.1)
    sim.world.drones[0].faults.link_cut = True
    sim.send("forward 50")  # never reaches the drone
    heard = sim.truth().received
    assert [(r.seq, r.text) for r in heard] == [(3, "rc 0 10 0 0"), (4, "forward 1000")]
    assert heard[1].t >= heard[0].t
    assert sim.truth().received == ()
