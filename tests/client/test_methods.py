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
