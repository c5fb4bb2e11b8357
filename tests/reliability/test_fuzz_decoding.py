"""Property tests: no input from the network can raise out of the command decoder or the state parser.

The default suite runs a few hundred examples per property; a dedicated run
uses 10 000: `HYPOTHESIS_PROFILE=fuzz ./deploy/run_tests.sh tests/reliability/test_fuzz_decoding.py`.
"""

from __future__ import annotations

import json
import os

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common import codec, sdk
from common.codec import Rejection, decode_command
from common.models import Command, StateFrame

settings.register_profile("ci", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile(
    "fuzz", max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def _arg(arg: sdk.Arg) -> st.SearchStrategy[int | str]:
    if arg.kind is sdk.ArgKind.INT:
        return st.integers(arg.lo, arg.hi)
    if arg.kind is sdk.ArgKind.CHOICE:
        return st.sampled_from(arg.choices)
    return st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789", min_size=1, max_size=sdk.MAX_TEXT_ARG)


@st.composite
def valid_commands(draw: st.DrawFn) -> Command:
    spec = draw(st.sampled_from([s for s in sdk.COMMANDS.values() if s.name not in ("curve",)]))
    args = tuple(draw(_arg(a)) for a in spec.args)
    if spec.name in ("go", "jump") and all(-20 <= int(v) <= 20 for v in args[:3]):
        args = (21, *args[1:])
    token = draw(st.none() | st.integers(0, 2**31) | st.text(max_size=16))
    return Command(
        cmd=spec.name, args=args, source=draw(st.none() | st.sampled_from(["teleop", "rrn"])), token=token
    )


def _is_valid(out: Command | Rejection) -> bool:
    if isinstance(out, Rejection):
        return bool(out.reason)
    sdk.check_args(out.cmd, out.args)  # raises if the decoder let an out-of-range command through
    return True


@given(st.binary(max_size=2048))
def test_arbitrary_bytes_decode_to_a_valid_command_or_a_reasoned_rejection(payload: bytes):
    assert _is_valid(decode_command(payload))


@given(
    st.lists(
        st.one_of(
            st.sampled_from(list(sdk.COMMANDS)), st.integers(-1000, 1000).map(str), st.text(max_size=8)
        ),
        max_size=9,
    ).map(" ".join)
)
def test_arbitrary_sdk_text_decodes_or_is_rejected(text: str):
    assert _is_valid(decode_command(text.encode("utf-8", "replace")))


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**40), 2**40)
    | st.floats(allow_nan=False)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


@given(st.dictionaries(st.sampled_from(["cmd", "args", "source", "token", "extra"]), json_values, max_size=5))
def test_arbitrary_maps_in_json_and_msgpack_decode_or_are_rejected(obj: dict[str, object]):
    assert _is_valid(decode_command(json.dumps(obj).encode()))
    assert _is_valid(decode_command(msgpack.packb(obj)))


@given(valid_commands())
def test_a_valid_command_survives_encode_and_decode_unchanged(command: Command):
    assert decode_command(codec.command_payload(command)) == command
    assert decode_command(command.model_dump_json().encode()) == command
    assert decode_command(command.sdk_text().encode()) == command.model_copy(
        update={"source": None, "token": None}
    )


GOOD_STATE = sdk.format_state_text({f: 0.0 for f in sdk.STATE_FIELDS} | {"agz": -1000.0, "bat": 80.0})


@given(st.binary(max_size=1500))
def test_random_state_datagrams_never_raise_anything_but_a_parse_error(data: bytes):
    _parse_or_reject(data)


@given(st.integers(0, len(GOOD_STATE)), st.binary(max_size=40))
def test_truncated_or_extended_state_datagrams_parse_or_are_rejected(cut: int, tail: bytes):
    _parse_or_reject(GOOD_STATE[:cut] + tail)


@given(st.fixed_dictionaries({f: st.floats(-1e7, 1e7, allow_nan=False) for f in sdk.STATE_FIELDS}))
def test_state_values_outside_their_bounds_are_clamped_and_always_flagged(values: dict[str, float]):
    sent = sdk.parse_state_text(sdk.format_state_text(values))
    frame = StateFrame.from_datagram("1", 0, 0.0, sdk.format_state_text(values))
    for name, (lo, hi) in sdk.STATE_BOUNDS.items():
        assert lo - 0.5 <= getattr(frame, name) <= hi + 0.5
        assert (name in frame.out_of_range) == (not lo <= sent[name] <= hi)


def _parse_or_reject(data: bytes) -> None:
    try:
        StateFrame.from_datagram("1", 0, 0.0, data)
    except sdk.StateParseError:
        pass
