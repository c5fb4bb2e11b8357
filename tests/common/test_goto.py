import pytest

from common.goto import body_cm, go_legs


def test_a_world_offset_is_turned_into_the_drones_body_frame():
    # Facing +y (yaw 90, counter-clockwise): 1 m along +x is 1 m to the drone's right.
    assert body_cm(1.0, 0.0, 0.5, 90.0) == pytest.approx((0.0, -100.0, 50.0), abs=1e-9)
    assert body_cm(0.0, 1.0, 0.0, 0.0) == pytest.approx((0.0, 100.0, 0.0))


def test_an_offset_within_the_sdks_20_cm_flies_no_go():
    assert go_legs((20.4, -19.0, 0.0), 50, "test") == []


def test_a_long_offset_is_split_into_equal_legs_that_add_up_to_it():
    legs = go_legs((1201.0, -30.0, 10.0), 60, "mission")
    assert [c.sdk_text() for c in legs] == ["go 400 -10 3 60", "go 401 -10 4 60", "go 400 -10 3 60"]
    assert {c.source for c in legs} == {"mission"}
