"""The driver publishes tello/<id>/state without building the model: the bytes must be the model's."""

from __future__ import annotations

import pytest

from common import codec, sdk
from common.models import StateFrame
from services.driver.loop import frame_payload
from tests.support import state_text

PLAIN = state_text(60)
PAD = b"mid:3;x:12;y:-40;z:85;mpry:1,-2,93;" + PLAIN
NO_MPRY = b"mid:-1;x:-100;y:-100;z:-100;" + PLAIN
# Several fields out of range at once (time and baro sit in other orders in the datagram and the frame).
WILD = PLAIN.replace(b"templ:60", b"templ:900").replace(b"baro:", b"baro:99999").replace(b"time:", b"time:1")
FLOATS = PLAIN.replace(b"pitch:", b"pitch:1.6;junk:yes;pitch:")


@pytest.mark.parametrize(
    "datagram", [PLAIN, PAD, NO_MPRY, WILD, FLOATS], ids=["plain", "pad", "no-mpry", "wild", "floats"]
)
def test_published_state_is_the_state_frames_own_encoding(datagram: bytes) -> None:
    payload = frame_payload("4", 17, 1765000000.25, sdk.state_fields(datagram))
    frame = StateFrame.from_datagram("4", 17, 1765000000.25, datagram)
    assert payload == codec.to_msgpack(frame)
    assert codec.decode(payload, StateFrame) == frame


def test_wild_values_are_clamped_and_named() -> None:
    frame = codec.decode(frame_payload("1", 0, 0.0, sdk.state_fields(WILD)), StateFrame)
    assert (frame.templ, frame.baro) == (150, 10000.0)
    assert set(frame.out_of_range) >= {"templ", "baro"}
    assert frame.mid is None and frame.mpry is None


def test_pad_prefix_is_carried() -> None:
    frame = codec.decode(frame_payload("1", 0, 0.0, sdk.state_fields(PAD)), StateFrame)
    assert (frame.mid, frame.pad_x, frame.pad_y, frame.pad_z, frame.mpry) == (3, 12, -40, 85, (1, -2, 93))


@pytest.mark.parametrize(
    "bad",
    [b"pitch:0;roll:0;", PLAIN.replace(b"bat:60", b"bat:inf"), PLAIN.replace(b"h:", b"h:x"), b"\xff" * 10],
    ids=["missing", "infinite", "not-a-number", "not-text"],
)
def test_a_bad_datagram_is_refused(bad: bytes) -> None:
    with pytest.raises(sdk.StateParseError):
        sdk.state_fields(bad)
