"""The recorder's pure core: samples to MCAP records and back, rotation, retention, pacing."""

from __future__ import annotations

from pathlib import Path

import msgpack

from common import codec
from common.models import VideoFrame
from services.recorder.archive import (
    JSON_FORM,
    MSGPACK_FORM,
    TEXT_FORM,
    Pacer,
    Rotation,
    expired,
    to_outgoing,
    to_record,
)


def test_a_msgpack_frame_is_kept_as_json_at_its_own_time_and_replays_as_the_same_msgpack():
    frame = {"id": "1", "seq": 7, "recv_time": 1765000000.123456, "h": 80, "baro": 12.5}
    rec = to_record("tello/1/state", msgpack.packb(frame), now=5.0)
    assert rec.form == JSON_FORM and rec.topic == "tello/1/state"
    assert rec.log_time_ns == 1765000000123456000
    out = to_outgoing(rec.form, rec.key, rec.data, rec.log_time_ns)
    assert out.encoding == codec.MSGPACK and msgpack.unpackb(out.payload) == frame


def test_an_access_unit_is_kept_as_its_msgpack_bytes_at_its_receive_time_and_replays_unchanged():
    unit = VideoFrame(id="1", seq=9, recv_time=1765000000.5, key=True, data=b"\x00\x00\x00\x01\x65\x88\xff")
    payload = codec.to_msgpack_binary(unit)
    rec = to_record("tello/1/video", payload, now=5.0)
    assert rec.form == MSGPACK_FORM and rec.topic == "tello/1/video" and rec.data == payload
    assert rec.log_time_ns == 1765000000500000000
    out = to_outgoing(rec.form, rec.key, rec.data, rec.log_time_ns)
    assert out.encoding == codec.MSGPACK and codec.decode(out.payload, VideoFrame) == unit


def test_an_sdk_text_command_is_kept_as_text_and_replays_as_the_same_bytes():
    rec = to_record("tello/1/cmd", b"forward 50", now=12.5)
    assert rec.form == TEXT_FORM and rec.topic == "tello/1/cmd:text" and rec.log_time_ns == 12_500_000_000
    assert to_outgoing(rec.form, rec.key, rec.data, rec.log_time_ns).payload == b"forward 50"


def test_a_file_rotates_at_its_size_or_its_age():
    r = Rotation(max_bytes=1000, max_age_s=60.0)
    assert not r.due(999, opened_at=0.0, now=59.9)
    assert r.due(1000, opened_at=0.0, now=1.0)
    assert r.due(10, opened_at=0.0, now=60.0)


def test_only_the_newest_files_are_kept():
    files = [Path(f"fleet-20261201-10000{i}-00{i}.mcap") for i in (3, 1, 2)]
    assert expired(files, keep=2) == [Path("fleet-20261201-100001-001.mcap")]
    assert expired(files, keep=5) == []


def test_replay_pace_follows_log_times_divided_by_speed():
    assert Pacer(2.0, first_ns=0).due_in(4_000_000_000, elapsed_s=1.0) == 1.0
    assert Pacer(0.0, first_ns=0).due_in(4_000_000_000, elapsed_s=0.0) == 0.0
