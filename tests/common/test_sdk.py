import pytest

from common import sdk

REAL_STATE = b"pitch:0;roll:0;yaw:-12;vgx:0;vgy:0;vgz:0;templ:61;temph:63;tof:10;h:0;bat:87;baro:182.36;time:0;agx:-2.00;agy:1.00;agz:-999.00;\r\n"


@pytest.mark.parametrize(
    "name,args",
    [
        ("forward", (20,)),
        ("forward", (500,)),
        ("cw", (1,)),
        ("ccw", (360,)),
        ("rc", (-100, 0, 100, 5)),
        ("go", (50, 0, 0, 10)),
        ("flip", ("l",)),
        ("speed", (100,)),
        ("battery?", ()),
        ("takeoff", ()),
        ("go", (0, 0, 100, 50, "m1")),
        ("go", (-500, 500, 30, 100, "m-2")),
        ("curve", (100, 0, 80, 100, 100, 80, 30, "m-1")),
        ("jump", (100, 0, 80, 50, -90, "m1", "m8")),
        ("mon", ()),
        ("moff", ()),
        ("mdirection", (0,)),
        ("mdirection", (2,)),
        ("ap", ("fleet", "secret123")),
        ("motoron", ()),
        ("motoroff", ()),
        ("throwfly", ()),
        ("reboot", ()),
        ("setfps", ("high",)),
        ("setbitrate", (5,)),
        ("setresolution", ("low",)),
        ("downvision", (0,)),
    ],
)
def test_commands_within_the_sdk_ranges_pass(name, args):
    assert sdk.check_args(name, args) == args


@pytest.mark.parametrize(
    "name,args,why",
    [
        ("forward", (19,), "out of range"),
        ("up", (501,), "out of range"),
        ("cw", (0,), "out of range"),
        ("rc", (0, 0, 0, 101), "out of range"),
        ("go", (10, 10, 10, 50), "within -20..20"),
        ("speed", (9,), "out of range"),
        ("flip", ("x",), "l r f b"),
        ("forward", ("50",), "integer"),
        ("forward", (True,), "integer"),
        ("forward", (), "takes 1"),
        ("barrel-roll", (), "unknown"),
        ("go", (0, 0, 100, 50, "m9"), "m1 m2 m3"),
        ("go", (0, 0, 100, 50, "m1", "m2"), "takes 4 or 5"),
        ("curve", (100, 0, 80, 100, 100, 80, 61, "m1"), "out of range"),
        ("jump", (100, 0, 80, 50, 90, "m1"), "takes 7"),
        ("jump", (100, 0, 80, 50, 400, "m1", "m2"), "out of range"),
        ("jump", (0, 0, 20, 50, 90, "m1", "m2"), "within -20..20"),
        ("mdirection", (3,), "out of range"),
        ("setfps", ("30",), "high middle low"),
        ("setbitrate", (-1,), "out of range"),
        ("setresolution", ("1080p",), "high low"),
        ("downvision", (2,), "out of range"),
        ("ap", ("my net", "pw"), "without spaces"),
        ("mon", (1,), "takes 0"),
    ],
)
def test_commands_outside_the_sdk_ranges_are_refused_with_the_reason(name, args, why):
    with pytest.raises(sdk.CommandError, match=why):
        sdk.check_args(name, args)


def test_only_commands_harmless_to_resend_are_repeatable():
    repeatable = {name for name, spec in sdk.COMMANDS.items() if spec.repeatable}
    for settles in ("mon", "moff", "mdirection", "setfps", "setbitrate", "setresolution", "downvision"):
        assert settles in repeatable
    for acts_once in ("go", "curve", "jump", "throwfly", "reboot", "ap", "wifi", "takeoff", "forward"):
        assert acts_once not in repeatable


def test_text_of_a_pad_command_types_the_pad_as_a_word():
    args = sdk.parse_args_text("jump", "100 0 80 50 90 m1 m-2".split())
    assert sdk.check_args("jump", args) == (100, 0, 80, 50, 90, "m1", "m-2")
    assert sdk.pad_of("jump", args) == "m1"
    assert sdk.pad_of("go", (0, 0, 100, 50, "m4")) == "m4"
    assert sdk.pad_of("go", (0, 0, 100, 50)) is None


def test_curve_radius_must_be_between_half_a_metre_and_ten():
    assert sdk.check_args("curve", (100, 100, 0, 200, 0, 0, 30))
    with pytest.raises(sdk.CommandError, match="radius"):
        sdk.check_args("curve", (100, 0, 0, 200, 0, 0, 30))


def test_real_drone_state_line_parses():
    v = sdk.parse_state_text(REAL_STATE)
    assert v["yaw"] == -12 and v["bat"] == 87 and v["baro"] == pytest.approx(182.36)


def test_mission_pad_prefix_and_unknown_keys_are_accepted():
    line = b"mid:-1;x:0;y:0;z:0;mpry:0,0,0;" + REAL_STATE.replace(b"\r\n", b"extra:5;\r\n")
    v = sdk.parse_state_text(line)
    assert v["mid"] == -1 and v["tof"] == 10


@pytest.mark.parametrize(
    "bad", [b"", b"\xff\xfe", b"pitch:0;roll", REAL_STATE[:40], b"pitch:nan;" + REAL_STATE, b"x" * 2000]
)
def test_broken_state_datagrams_raise_a_parse_error(bad):
    with pytest.raises(sdk.StateParseError):
        sdk.parse_state_text(bad)


def test_format_then_parse_round_trips_with_integer_quantization():
    values = sdk.parse_state_text(REAL_STATE)
    values["vgx"] = 4.6
    again = sdk.parse_state_text(sdk.format_state_text(values, mission_pad=True))
    assert again["vgx"] == 5 and again["baro"] == pytest.approx(182.36)


def test_a_formatted_state_datagram_is_the_drones_line_to_the_byte():
    values = sdk.parse_state_text(REAL_STATE)
    assert sdk.format_state_text(values) == REAL_STATE
    values |= {"yaw": -12.5, "vgx": 2.5, "time": 7.9, "agx": -0.001, "mid": 3, "x": 41.6, "mpry_yaw": -7.2}
    text = sdk.format_state_text(values, mission_pad=True).decode()
    # rounded half to even as the drone's integers, time truncated, a tiny negative kept as -0.00
    assert text.startswith("mid:3;x:42;y:-200;z:-200;mpry:0,0,-7;pitch:")
    assert ";yaw:-12;vgx:2;" in text and ";time:7;agx:-0.00;" in text and text.endswith(";\r\n")
