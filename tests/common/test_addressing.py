import pytest

from common.addressing import drone_address, drone_numbers, nth_address


def test_drone_n_lives_at_the_nth_address_of_the_scheme():
    assert drone_address("127.0.1.1", 1) == "127.0.1.1"
    assert drone_address("127.0.1.1", 7) == "127.0.1.7"
    assert drone_address("127.0.2.1", 200) == "127.0.2.200"


def test_addresses_past_254_carry_into_the_next_block_and_skip_0_and_255():
    assert nth_address("127.0.1.1", 253) == "127.0.1.254"
    assert nth_address("127.0.1.1", 254) == "127.0.2.1"
    with pytest.raises(ValueError):
        nth_address("127.0.1.0", 0)


def test_numeric_ids_are_their_own_numbers_others_count_in_order():
    assert drone_numbers(["3", "5"]) == {"3": 3, "5": 5}
    assert drone_numbers(["alpha", "beta"]) == {"alpha": 1, "beta": 2}
