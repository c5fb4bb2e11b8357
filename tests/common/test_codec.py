import json

import msgpack
import pytest

from common import codec
from common.codec import Rejection, decode_command
from common.models import Command, Pose


def test_the_three_command_forms_decode_to_the_same_command():
    text = decode_command(b"forward 50")
    js = decode_command(json.dumps({"cmd": "forward", "args": [50]}).encode())
    mp = decode_command(msgpack.packb({"cmd": "forward", "args": [50]}))
    assert text == js == mp == Command(cmd="forward", args=(50,))


def test_token_and_source_survive_and_are_kept_on_rejection():
    ok = decode_command(json.dumps({"cmd": "land", "source": "teleop", "token": "t1"}).encode())
    assert isinstance(ok, Command) and ok.token == "t1" and ok.source == "teleop"
    bad = decode_command(json.dumps({"cmd": "forward", "args": [5], "token": "t2"}).encode())
    assert isinstance(bad, Rejection) and bad.token == "t2" and "out of range" in bad.reason


@pytest.mark.parametrize(
    "payload,why",
    [
        (b"", "empty"),
        (b"x" * 2000, "too large"),
        (b"\xc1\xff", "undecodable"),
        (b"{bad json", "malformed"),
        (b"[1, 2]", "map"),
        (b'{"cmd": "forward", "args": [50], "speed": 3}', "extra"),
        (b"fly away", "unknown"),
    ],
)
def test_bad_payloads_are_rejected_with_a_reason(payload, why):
    out = decode_command(payload)
    assert isinstance(out, Rejection)
    assert why in out.reason.lower()


def test_stream_messages_round_trip_through_msgpack_and_json():
    pose = Pose(
        id="1", t=1.0, x=0.5, y=-0.5, z=0.8, yaw=-90, vx=0, vy=0, vz=0, flight_state="Hovering", stale=False
    )
    assert codec.decode(codec.to_msgpack(pose), Pose) == pose
    payload, enc = codec.encode(pose)
    assert enc == codec.JSON and json.loads(payload)["flight_state"] == "Hovering"
    payload, enc = codec.encode(pose, "msgpack")
    assert enc == codec.MSGPACK and codec.decode(payload, Pose) == pose


def test_decoding_garbage_as_a_model_raises_decode_error():
    with pytest.raises(codec.DecodeError):
        codec.decode(b"\xc1", Pose)
    with pytest.raises(codec.DecodeError, match=r"\bx: Field required"):  # names the missing field
        codec.decode(b'{"id": "1"}', Pose)
