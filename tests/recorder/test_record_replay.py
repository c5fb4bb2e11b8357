"""The recorder and replay against real processes on loopback, read back with the `mcap` reader."""

from __future__ import annotations

import json
import signal
import struct
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import msgpack
import pytest
import zenoh
from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from common import codec, keys
from common.models import Event, Pose, VideoFrame
from common.video import Decoder
from services.recorder.archive import to_record
from services.recorder.config import RecorderConfig
from services.recorder.reader import read_recording
from services.recorder.writer import FlightWriter
from tests.support import BLOCK, Collector, Processes, Stack, wait_alive, wait_until
from tests.support.processes import Proc
from tests.support.stack import write_config


def read_back(files: list[Path]) -> dict[str, list[object]]:
    """Every recorded message per Zenoh key, in file order, as plain data (the mcap stream reader)."""
    out: dict[str, list[object]] = defaultdict(list)
    for path in files:
        channels: dict[int, Channel] = {}
        with open(path, "rb") as f:
            try:
                for record in StreamReader(f, skip_magic=False).records:
                    if isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        ch = channels[record.channel_id]
                        if ch.metadata["form"] == "msgpack":
                            continue  # the camera: test_a_recorded_camera_stream_... reads it
                        obj = json.loads(record.data)
                        out[ch.metadata["key"]].append(obj["text"] if ch.metadata["form"] == "text" else obj)
            except (EndOfFile, RecordLengthLimitExceeded):
                pass  # a killed recorder's file: no summary, perhaps a cut-off last chunk; it ends there
    return out


class KeyLog:
    """What a test subscriber saw on tello/**, per key, in arrival order."""

    def __init__(self, session: zenoh.Session):
        self.items: dict[str, list[object]] = defaultdict(list)
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(keys.fleet(), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        try:
            obj: object = codec.decode_obj(payload)
        except codec.DecodeError:
            obj = payload.decode()
        if not isinstance(obj, dict):
            obj = payload.decode()
        with self._lock:
            self.items[str(sample.key_expr)].append(obj)

    def close(self) -> dict[str, list[object]]:
        self._sub.undeclare()
        with self._lock:
            return {k: list(v) for k, v in self.items.items()}


# The twin's events on tello/<id>/events (services/twin/twin.py); the driver publishes the others there.
TWIN_EVENTS = {"info", "recording", "stale", "fresh"}


def by_publisher(key: str, messages: list[object]) -> list[list[object]]:
    """A key's messages, one list per publisher: Zenoh keeps each publisher's order, but two
    subscribers may see two publishers' messages interleaved differently (the twin's `recording`
    and the driver's `accepted`, both caused by one takeoff)."""
    if not key.endswith("/events"):
        return [messages]
    twin = [m for m in messages if isinstance(m, dict) and m.get("type") in TWIN_EVENTS]
    return [twin, [m for m in messages if m not in twin]]


# Small chunks flushed often, so that a test's few seconds fill several.
RECORDER = {"recorder": {"flush_s": 0.2, "chunk_kb": 16}}


def recordings(stack: Stack) -> list[Path]:
    return sorted(stack.record_dir.glob("fleet-*.mcap"))


def recorded_so_far(stack: Stack) -> dict[str, list[object]]:
    """read_back of the files the recorder is still writing: what its flushed chunks hold by now."""
    try:
        return read_back(recordings(stack))
    except (McapError, EOFError, struct.error):  # a file just opened, not even its header yet
        return {}


def wait_recording(stack: Stack, key: str, put: Callable[[], None] | None = None) -> None:
    """Wait until the recorder's files hold a message on `key` (`put` one before each look): its
    subscription has reached the router. Its file alone does not say so: it opens that before its session."""

    def recorded() -> bool:
        if put is not None:
            put()
        return bool(recorded_so_far(stack).get(key))

    wait_until(recorded, 30.0, interval=0.2, what=f"{key} in the recording")


def fly(zsession: zenoh.Session, events: Collector[Event], drone: str) -> None:
    for text in ("takeoff", "forward 50", "ccw 90", "left 30", "land"):
        zsession.put(keys.cmd(drone), text.encode(), congestion_control=BLOCK)
        events.wait_for(lambda e: e.type == "answered" and e.cmd == text, 25.0, f"{text} answered")


@pytest.mark.timeout(180)
def test_a_recorded_flight_has_every_message_in_order_and_replays_into_a_fresh_twin_within_1_mm(
    procs: Processes, router, zsession, tmp_path
):
    config = {**RECORDER, "sim": {"noise": True}}  # the twin's estimate, sensor noise and all, replays alike
    stack = Stack.start(procs, router, ("sim", "driver", "twin", "recorder"), config=config, tmp=tmp_path)
    recorder = stack.running["recorder"]
    wait_until(lambda: recordings(stack), 20.0, what="the recorder's file")
    poses = Collector(zsession, keys.twin_pose("1"), Pose)
    poses.wait_for(lambda p: not p.stale, 30.0, "a fresh twin pose")
    wait_recording(stack, keys.twin_pose("1"))
    seen = KeyLog(zsession)
    events = Collector(zsession, keys.events("1"), Event)
    fly(zsession, events, "1")
    time.sleep(1.0)
    live = seen.close()
    compared = (keys.state("1"), keys.cmd("1"), keys.events("1"), keys.twin_pose("1"), keys.sim_truth("1"))
    # What the test's subscriber got last reaches the recorder a moment later, perhaps: in its file first.
    wait_until(
        lambda: (
            (now := recorded_so_far(stack))
            and all(live[k][-1] in now.get(k, []) for k in compared if live.get(k))
        ),
        20.0,
        interval=0.5,
        what="the recorder holding the last message the test saw on each key",
    )
    assert recorder.stop() == 0
    recorded = read_back(recordings(stack))

    for key in compared:
        assert live[key], key
        for want, got in zip(by_publisher(key, live[key]), by_publisher(key, recorded[key])):
            if not want:
                continue  # this publisher said nothing on the key while the test listened
            start = got.index(want[0])
            assert got[start : start + len(want)] == want, f"{key}: the recording differs from what was live"
    assert "forward 50" in recorded[keys.cmd("1")]

    # A fresh twin under another id, fed the recorded driver stream, must estimate the same poses.
    stack.service("twin", ids=["r1"])
    wait_alive(zsession, ["r1"], "twin", timeout=20.0)
    replayed = Collector(zsession, keys.twin_pose("r1"), Pose)
    replay = procs.service(
        "services.recorder",
        "replay",
        *map(str, recordings(stack)),
        "--zenoh",
        router,
        "--only",
        "state,cmd,events",
        "--as",
        "1=r1",
        "--speed",
        "2",
    )
    assert replay.popen.wait(120) == 0
    recorded_by_seq = {
        p["seq"]: p for p in recorded[keys.twin_pose("1")] if isinstance(p, dict) and p.get("seq")
    }

    def paired() -> list[tuple[dict, Pose]]:
        return [(recorded_by_seq[p.seq], p) for p in replayed.snapshot() if p.seq in recorded_by_seq]

    # The fresh twin's poses of the last replayed frames come a moment after the replay has ended.
    wait_until(lambda: len(paired()) >= len(recorded_by_seq) - 1, 10.0, what="the replayed twin's poses")
    pairs = paired()
    assert len(pairs) >= len(recorded_by_seq) - 1 and len(pairs) > 50
    flown = [(r, p) for r, p in pairs if r["z"] > 0.3]
    assert flown, "the replay covers the flight"
    for r, p in pairs:
        assert abs(p.x - r["x"]) < 1e-3 and abs(p.y - r["y"]) < 1e-3 and abs(p.z - r["z"]) < 1e-3, p.seq


@pytest.mark.timeout(90)
def test_a_recorder_killed_with_sigkill_leaves_a_file_readable_up_to_its_last_chunk(
    procs: Processes, router, zsession, tmp_path
):
    stack = Stack.start(procs, router, ("recorder",), config=RECORDER, tmp=tmp_path)
    recorder = stack.running["recorder"]
    wait_until(lambda: recordings(stack), 20.0, what="the recorder's file")
    probe = msgpack.packb({"id": "8", "seq": 0, "recv_time": time.time()})
    wait_recording(
        stack, keys.state("8"), lambda: zsession.put(keys.state("8"), probe, congestion_control=BLOCK)
    )
    key = keys.state("9")
    sent_at: list[float] = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        zsession.put(
            key,
            msgpack.packb({"id": "9", "seq": len(sent_at), "recv_time": time.time()}),
            congestion_control=BLOCK,
        )
        sent_at.append(time.monotonic())
        time.sleep(0.01)
    # Everything sent is in finished chunks once the last one is.
    wait_until(
        lambda: [m["seq"] for m in recorded_so_far(stack).get(key, [])][-1:] == [len(sent_at) - 1],
        20.0,
        interval=0.2,
        what="the last message in a finished chunk",
    )
    recorder.signal(signal.SIGKILL)
    recorder.popen.wait(10)
    got = [m["seq"] for m in read_back(recordings(stack))[key]]
    assert got == list(range(len(got))), "the readable part is what was sent, in order"
    assert len(got) == len(sent_at)


@pytest.mark.timeout(120)
def test_a_recorded_camera_stream_reads_back_as_the_same_access_units_and_replays_them(
    procs: Processes, router, zsession, tmp_path
):
    stack = Stack.start(procs, router, config=RECORDER, session=zsession, tmp=tmp_path)
    stack.start_sim("--camera-size", "160x120")
    stack.start_driver()
    recorder = stack.service("recorder")
    wait_until(lambda: recordings(stack), 20.0, what="the recorder's file")
    wait_recording(stack, keys.state("1"))
    live = Collector(zsession, keys.video("1"), VideoFrame)
    stack.put("streamon")
    stack.wait_event("1", 5.0, "streamon answered", type="answered", cmd="streamon", reply="ok")
    wait_until(lambda: len(live.snapshot()) >= 45, 15.0, what="45 access units")
    stack.put("streamoff")
    stack.wait_event("1", 5.0, "streamoff answered", type="answered", cmd="streamoff", reply="ok")
    stack.wait_video_stopped("1")  # frames still on their way when the answer came
    assert recorder.stop() == 0

    published = live.snapshot()
    stored = [s for path in recordings(stack) for s in read_recording(path) if s.key == keys.video("1")]
    assert {s.form for s in stored} == {"msgpack"}
    recorded = [codec.decode(s.data, VideoFrame) for s in stored]
    assert recorded == published  # every access unit, bit for bit, in order
    assert [s.log_time_ns for s in stored] == [round(f.recv_time * 1e9) for f in published]

    replayed = Collector(zsession, keys.video("r1"), VideoFrame)
    replay = procs.service(
        "services.recorder",
        "replay",
        *map(str, recordings(stack)),
        *("--zenoh", router, "--only", "video", "--as", "1=r1"),
    )
    assert replay.popen.wait(60) == 0
    wait_until(lambda: len(replayed.snapshot()) >= len(recorded), 5.0, what="the replayed stream")
    assert replayed.snapshot() == recorded
    decoder = Decoder()
    pictures = [p for f in replayed.snapshot() for p in decoder.decode(f)]
    assert len(pictures) >= 30 and pictures[0].shape == (120, 160, 3) and decoder.errors == 0


def replay_at_once(procs: Processes, files: list[Path], router: str, *flags: str) -> Proc:
    """tello-replay of `files` at once (--speed 0)."""
    return procs.service(
        "services.recorder", "replay", *map(str, files), "--zenoh", router, "--speed", "0", *flags
    )


def _write_recording(directory: Path, drone: str) -> list[Path]:
    """A short recording of a flight's commands and state, written by the recorder's own writer."""
    writer = FlightWriter(RecorderConfig(dir=directory))
    t0 = time.time() - 10.0
    for n, text in enumerate(("takeoff", "forward 100", "land")):
        writer.write(to_record(keys.cmd(drone), text.encode(), t0 + n))
        frame = {"id": drone, "seq": n, "recv_time": t0 + n + 0.5, "h": 80}
        writer.write(to_record(keys.state(drone), msgpack.packb(frame), t0 + n + 0.5))
    writer.close()
    return sorted(directory.glob("fleet-*.mcap"))


@pytest.mark.timeout(60)
def test_a_replay_onto_a_drone_whose_driver_is_live_is_refused_and_puts_nothing(
    procs: Processes, router, zsession, tmp_path
):
    files = _write_recording(tmp_path / "flights", "1")
    driver = zsession.liveliness().declare_token(keys.alive("1", "driver"))
    heard = KeyLog(zsession)
    try:
        refused = replay_at_once(procs, files, router)
        assert refused.popen.wait(30) == 2
        assert "live on this router: drone 1 (driver)" in refused.log() and "--as 1=r1" in refused.log()

        # Under another id the same recording plays, every message of it.
        renamed = replay_at_once(procs, files, router, "--as", "1=r1")
        assert renamed.popen.wait(30) == 0
        wait_until(lambda: len(heard.items.get(keys.cmd("r1"), [])) == 3, 5.0, what="the replayed commands")
    finally:
        seen = heard.close()
        driver.undeclare()
    assert seen[keys.cmd("r1")] == ["takeoff", "forward 100", "land"]
    assert not any(keys.parse(k).drone_id == "1" for k in seen), "nothing reached the live drone"


@pytest.mark.timeout(60)
def test_a_recorder_given_an_id_records_that_drone_only(procs: Processes, router, zsession, tmp_path):
    flights = tmp_path / "flights"
    config = write_config(tmp_path / "stack.toml", RECORDER)
    recorder = procs.service(
        "services.recorder", "--id", "2", "--dir", str(flights), "--zenoh", router, "--config", str(config)
    )

    def recorded() -> dict[str, list[object]]:
        try:
            return read_back(sorted(flights.glob("fleet-*.mcap")))
        except (McapError, EOFError, struct.error):
            return {}

    def put_both() -> bool:
        for drone in ("1", "2"):
            zsession.put(keys.cmd(drone), b"battery?")
        return bool(recorded().get(keys.cmd("2")))

    wait_until(put_both, 30.0, interval=0.3, what="drone 2's commands in the recording")
    assert recorder.stop() == 0
    assert set(recorded()) == {keys.cmd("2")}


@pytest.mark.timeout(60)
def test_a_replay_leaves_out_the_fleets_keys_while_a_mission_service_is_live(
    procs: Processes, router, zsession, tmp_path
):
    files = _write_recording(tmp_path / "flights", "1")
    writer = FlightWriter(RecorderConfig(dir=tmp_path / "fleet"))
    writer.write(to_record(keys.mission_control(), b"abort", time.time() - 5.0))
    writer.write(to_record(keys.cmd("1"), b"land", time.time() - 4.0))
    writer.close()
    files += sorted((tmp_path / "fleet").glob("fleet-*.mcap"))
    mission = zsession.liveliness().declare_token(keys.alive("1", "mission"))
    heard = KeyLog(zsession)
    try:
        replay = replay_at_once(procs, files, router, "--as", "1=r1")
        assert replay.popen.wait(30) == 0
        wait_until(lambda: len(heard.items.get(keys.cmd("r1"), [])) == 4, 5.0, what="the replayed commands")
    finally:
        seen = heard.close()
        mission.undeclare()
    assert keys.mission_control() not in seen, "a recorded abort would stop the live mission"
    assert "tello/fleet/... keys are left out" in replay.log()
