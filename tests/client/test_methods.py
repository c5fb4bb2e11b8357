"""The generated methods take their arguments as Python functions do: by position, by name, or refuse."""

from __future__ import annotations

import pytest

from tello_twin import commands

METHODS = {m.name: m for m in commands.methods()}


def test_positional_and_named_arguments_give_the_sdk_order() -> None:
    go = METHODS["go"]
    assert go.arguments(None, (100, 0, 50, 60), {}) == (100, 0, 50, 60)
    assert go.arguments(None, (100,), {"speed": 60, "z": 50, "y": 0}) == (100, 0, 50, 60)
    assert METHODS["battery"].arguments(None, (), {}) == ()


@pytest.mark.parametrize(
    "name,args,kwargs",
    [
        ("forward", (), {}),
        ("forward", (50, 60), {}),
        ("forward", (50,), {"x": 50}),
        ("battery", (), {"x": 1}),
    ],
)
def test_a_wrong_call_raises_the_type_error_of_its_signature(name: str, args: tuple, kwargs: dict) -> None:  # type: ignore[type-arg]
    m = METHODS[name]
    with pytest.raises(TypeError) as expected:
        m.signature().bind(None, *args, **kwargs)
    with pytest.raises(TypeError) as got:
        m.arguments(None, args, kwargs)
    assert str(got.value) == str(expected.value)


def test_a_pad_is_an_optional_last_argument_by_position_or_by_name() -> None:
    go, curve = METHODS["go"], METHODS["curve"]
    assert go.arguments(None, (100, 0, 50, 60, "m1"), {}) == (100, 0, 50, 60, "m1")
    assert go.arguments(None, (100, 0, 50), {"speed": 60, "mid": "m2"}) == (100, 0, 50, 60, "m2")
    assert go.arguments(None, (100, 0, 50), {"speed": 60}) == (100, 0, 50, 60)
    assert curve.arguments(None, (50, 50, 0, 100, 0, 0, 30), {"mid": "m3"})[-1] == "m3"
    assert "[mid]" in go.doc()
    with pytest.raises(TypeError):
        go.arguments(None, (100, 0, 50, 60, "m1", "m2"), {})


def test_every_command_waits_longer_than_the_driver_would_and_a_pad_adds_its_reach() -> None:
    from common.timeouts import DEFAULT_TIMES, answer_timeout
    from tello_twin.drone import SLOWEST_CM_S, default_timeout

    cases = [
        ("jump", (100, 0, 100, 10, 90, "m1", "m2")),
        ("go", (100, 0, 50, 60, "m1")),
        ("curve", (50, 50, 0, 100, 0, 0, 30, "m1")),
        ("throwfly", ()),
        ("forward", (500,)),
        ("battery?", ()),
    ]
    for name, args in cases:
        assert default_timeout(name, args) > answer_timeout(name, args, SLOWEST_CM_S, DEFAULT_TIMES), name
    # jump at 10 cm/s flies 141 cm and twice a pad's reach, and turns up to a full circle
    assert default_timeout(*cases[0]) > 5 + (141 + 300) / 10 + 12
    assert default_timeout("go", (100, 0, 50, 60, "m1")) > default_timeout("go", (100, 0, 50, 60))


def test_numpy_integers_are_integers_and_booleans_and_floats_are_refused_with_a_reason() -> None:
    import numpy as np
    from pydantic import ValidationError

    from common.models import Command

    command = Command(cmd="forward", args=(np.int64(50),))
    assert command.args == (50,) and type(command.args[0]) is int and command.sdk_text() == "forward 50"
    for bad in (True, 50.0):
        with pytest.raises(ValidationError, match="an SDK argument is an integer or a word"):
            Command(cmd="forward", args=(bad,))
