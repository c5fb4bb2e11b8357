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


def _stream_messages():
    from common.models import (
        Collision,
        DriverStatus,
        Event,
        ReceivedCommand,
        SimTruth,
        StateFrame,
        VideoHealth,
    )

    frame = StateFrame.from_datagram(
        "7",
        12,
        1700000000.25,
        b"mid:3;x:10;y:-20;z:80;mpry:1,2,-3;pitch:1;roll:-2;yaw:-45;vgx:3;vgy:0;vgz:-1;templ:60;temph:62;"
        b"tof:90;h:80;bat:87;baro:100.82;time:12;agx:1.00;agy:-2.00;agz:-999.00;\r\n",
    )
    pose = Pose(
        id="7", t=1.5, x=0.5, y=-0.5, z=0.8, yaw=-90, vx=0, vy=0, vz=0, flight_state="Hovering", stale=False
    )
    truth = SimTruth(
        id="7",
        t=2.0,
        x=1,
        y=2,
        z=0.8,
        yaw=3,
        vx=0,
        vy=0,
        vz=0,
        flying=True,
        battery=93.25,
        flight_state="MovingLeft",
        collision=Collision(t=1.0, what="wall", speed=0.4, crashed=False),
        received=(
            ReceivedCommand(seq=1, t=1.0, text="command"),
            ReceivedCommand(seq=2, t=1.1, text="takeoff"),
        ),
    )
    status = DriverStatus(
        id="7",
        t=3.0,
        link="up",
        state_age=0.1,
        queue=0,
        battery=80,
        flying=False,
        last_cmd=None,
        last_reply=None,
        controllers=("teleop",),
        video=VideoHealth(fps=30, kbps=900.5, frames=3, key_frames=1, gaps=0, dropped=0, age=None),
    )
    event = Event(type="answered", id="7", t=4.0, cmd="forward 50", reply="ok", token=3, rtt_ms=12.5)
    return [
        frame,
        pose,
        pose.model_copy(update={"stale": True}),
        truth,
        status,
        event,
        Command(cmd="cw", args=[90]),
    ]


@pytest.mark.parametrize("msg", _stream_messages(), ids=lambda m: type(m).__name__)
def test_the_fast_msgpack_encoding_is_byte_for_byte_the_model_dump_one(msg):
    assert codec.to_msgpack(msg) == msgpack.packb(msg.model_dump(mode="json"), use_bin_type=True)
    assert codec.decode(codec.to_msgpack(msg), type(msg)) == msg


def test_decode_or_none_drops_what_is_not_the_model():
    pose = Pose(id="1", t=1.0, x=0, y=0, z=0, yaw=0, vx=0, vy=0, vz=0, flight_state="Hovering", stale=False)
    assert codec.decode_or_none(codec.to_msgpack(pose), Pose) == pose
    assert codec.decode_or_none(b"\xc1", Pose) is None
    assert codec.decode_or_none(b'{"id": "1"}', Pose) is None


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("{action: run}", "malformed JSON"),
        ('["run"]', "must be an object"),
        ('{"action": "run", "speed": 3}', r"unknown field\(s\): speed"),
    ],
)
def test_a_json_control_that_is_not_an_object_of_known_fields_is_refused_with_the_reason(text, why):
    with pytest.raises(codec.DecodeError, match=why):
        codec.control_object(text, ("action", "mission"))
    assert codec.control_object('{"action": "abort"}', ("action", "mission")) == {"action": "abort"}
