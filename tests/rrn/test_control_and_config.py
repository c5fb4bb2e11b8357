from pathlib import Path

import pytest

from common.config import ConfigError, load_section
from services.rrn.config import RrnConfig
from services.rrn.control import Control, ControlError, parse_control


@pytest.mark.parametrize(
    "payload, expected",
    [
        (b"record", Control("record")),
        (b"record lap1", Control("record", "lap1")),
        (b"stop", Control("stop")),
        (b"abort\n", Control("abort")),
        (b"repeat", Control("repeat", "last")),
        (b"repeat lap1 open", Control("repeat", "lap1", "open")),
        (b'{"action": "repeat", "route": "last", "mode": "closed"}', Control("repeat", "last", "closed")),
        (b'{"action": "stop"}', Control("stop")),
    ],
)
def test_control_messages_in_text_and_json(payload: bytes, expected: Control):
    assert parse_control(payload) == expected


@pytest.mark.parametrize(
    "payload, needle",
    [
        (b"fly", "unknown control"),
        (b"repeat x sideways", "mode"),
        (b'{"action": "jump"}', "action"),
        (b'{"action": "repeat", "speed": 3}', "unknown field"),
        (b"", "empty"),
        (b"\xff\xfe", "UTF-8"),
        # a fleet repeat's drone list
        (b"repeat lap on", "at least one"),
        (b"repeat lap on 2/3", "invalid drone id"),
        (b"repeat lap on *", "name the drones"),
        (b'{"action": "abort", "on": ["2"]}', "only with repeat"),
    ],
)
def test_bad_control_messages_say_what_is_wrong(payload: bytes, needle: str):
    with pytest.raises(ControlError, match=needle):
        parse_control(payload)


def test_config_defaults_and_a_bad_value_named(tmp_path: Path):
    cfg = load_section(RrnConfig, None, "rrn")
    assert cfg.validation_radius == 0.3 and cfg.mode == "closed"
    f = tmp_path / "c.toml"
    f.write_text("[rrn]\nvalidation_radius = -1\n")
    with pytest.raises(ConfigError, match="validation_radius"):
        load_section(RrnConfig, f, "rrn")
