import pytest

from common import keys


def test_keys_follow_the_table():
    assert keys.state("1") == "tello/1/state"
    assert keys.cmd("alpha") == "tello/alpha/cmd"
    assert keys.twin_pose("*") == "tello/*/twin/pose"
    assert keys.alive_control("1", "teleop") == "tello/1/alive/control/teleop"
    assert keys.alive_control_all("1") == "tello/1/alive/control/*"
    assert keys.sim_faults("7") == "tello/7/sim/faults"


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "q?", "#1", "a b", "..", "x" * 65])
def test_ids_that_are_not_one_plain_chunk_are_refused(bad):
    with pytest.raises(keys.InvalidDroneId):
        keys.cmd(bad)


def test_drone_id_of_a_concrete_key():
    assert keys.drone_id_of("tello/42/twin/pose") == "42"
    with pytest.raises(ValueError):
        keys.drone_id_of("other/1/state")


def test_served_id_names_the_id_chunk_of_a_drone_key_and_nothing_for_another_key():
    assert keys.served_id(keys.state("17")) == "17"
    assert keys.served_id(keys.twin_pose("a.b")) == "a.b"
    assert keys.served_id("other/17/state") == ""
    assert keys.served_id("tello") == ""
