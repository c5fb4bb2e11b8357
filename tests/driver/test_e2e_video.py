"""The camera end to end: sim drones stream H.264 after `streamon`, the driver publishes access units,
subscribers decode them, `tello-cli video` records them."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import av
import numpy as np
import pytest
import zenoh

from common import codec, keys
from common.models import VideoFrame
from common.video import Decoder
from services.sim.scene import PALETTE_RGB, WALL_NAMES
from tests.support import ROOT, Processes, Stack, client_config, start_router, wait_until

SIZE = (160, 120)


class Viewer:
    """Subscribes to one drone's video, keeps every sample and the frames a decoder makes of them."""

    def __init__(self, session: zenoh.Session, drone: str):
        self.samples: list[VideoFrame] = []
        self.images: list[np.ndarray] = []
        self.decoder = Decoder()
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(keys.video(drone), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        frame = codec.decode(sample.payload.to_bytes(), VideoFrame)
        images = self.decoder.decode(frame)
        with self._lock:
            self.samples.append(frame)
            self.images += images

    def count(self) -> int:
        with self._lock:
            return len(self.images)

    def latest(self) -> np.ndarray:
        with self._lock:
            return self.images[-1]

    def frames_after(self, n: int) -> list[np.ndarray]:
        with self._lock:
            return self.images[n:]

    def close(self) -> None:
        self._sub.undeclare()


def wall_in_view(rgb: np.ndarray) -> str:
    """Which wall fills the upper middle of the picture (nearest wall colour of the sim's palette)."""
    h, w = rgb.shape[:2]
    mean = rgb[h // 10 : h // 3, w // 4 : 3 * w // 4].reshape(-1, 3).mean(axis=0)
    name, _ = min(
        ((n, float(np.linalg.norm(PALETTE_RGB[k] - mean))) for k, n in WALL_NAMES.items()), key=lambda c: c[1]
    )
    return name


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    procs = Processes(tmp_path_factory.mktemp("video"))
    try:
        router = start_router(procs)
        with zenoh.open(client_config(router)) as session:
            s = Stack.start(procs, router, ids=["1", "2"], session=session)
            s.start_sim("--camera-size", f"{SIZE[0]}x{SIZE[1]}")
            s.start_driver()
            yield s
    except BaseException:
        print(procs.dump_logs())
        raise
    finally:
        procs.stop_all()


def stream_on(stack: Stack, drone: str) -> None:
    stack.put("streamon", drone)
    stack.wait_event(drone, 5.0, f"streamon answered by {drone}", type="answered", cmd="streamon", reply="ok")


@pytest.mark.timeout(90)
def test_streams_of_two_drones_never_mix_and_frames_change_as_a_drone_turns(stack: Stack) -> None:
    one, two = Viewer(stack.session, "1"), Viewer(stack.session, "2")
    try:
        stream_on(stack, "2")
        wait_until(lambda: two.count() >= 15, 15.0, what="drone 2's first decoded frames")
        assert one.samples == []  # drone 1 got no streamon: nothing of drone 2's stream on its key
        stream_on(stack, "1")
        wait_until(lambda: one.count() >= 15, 15.0, what="drone 1's first decoded frames")

        still = [wall_in_view(f) for f in two.frames_after(0)[-10:]]
        assert still == ["+x"] * 10  # standing at power-on: the wall ahead
        before = two.latest().astype(int)
        stack.take_off("2")
        stack.put("cw 90", "2")
        stack.wait_event("2", 10.0, "cw 90 answered", type="answered", cmd="cw 90", reply="ok")
        n = two.count()
        wait_until(lambda: two.count() >= n + 10, 10.0, what="frames after the turn")
        after = two.latest()
        assert wall_in_view(after) == "-y"  # turned right: the wall on the right
        assert np.abs(after.astype(int) - before).mean() > 30
        assert wall_in_view(one.latest()) == "+x"  # drone 1 did not turn, and its frames show it

        for viewer, drone in ((one, "1"), (two, "2")):
            seqs = [f.seq for f in viewer.samples]
            assert all(f.id == drone for f in viewer.samples)
            # One stream in order. Not necessarily gap-free: the driver publishes video with DROP, and a
            # loaded machine does drop a frame now and then (the decoder then waits for a key frame).
            assert seqs == sorted(set(seqs))
            assert viewer.samples[0].key  # subscribed before streamon: the driver starts at a key frame
            assert viewer.decoder.errors == 0
            assert all(img.shape == (SIZE[1], SIZE[0], 3) for img in viewer.frames_after(0))
    finally:
        one.close()
        two.close()

    status = stack.status("2")
    assert status is not None and status.video is not None
    assert status.video.fps > 10 and status.video.kbps > 0 and status.video.gaps == 0
    assert status.video.frames >= 25 and status.video.key_frames >= 1 and status.video.age < 1.0
    # The driver measures its own share (kernel arrival -> put): there, and ordered, whatever its size.
    assert status.video.publish_ms_p50 is not None and status.video.publish_ms_p99 is not None
    assert 0 < status.video.publish_ms_p50 <= status.video.publish_ms_p99


@pytest.mark.timeout(60)
def test_streamoff_stops_the_stream(stack: Stack) -> None:
    viewer = Viewer(stack.session, "1")
    try:
        stream_on(stack, "1")
        wait_until(lambda: viewer.samples, 10.0, what="drone 1's video")
        stack.put("streamoff", "1")
        stack.wait_event("1", 5.0, "streamoff answered", type="answered", cmd="streamoff", reply="ok")
        stack.wait_video_stopped("1")  # frames still on their way when the answer came
        n = len(viewer.samples)
        time.sleep(1.0)
        assert len(viewer.samples) == n
    finally:
        viewer.close()


@pytest.mark.timeout(60)
def test_tello_cli_video_writes_an_mp4_with_the_frames_it_prints(stack: Stack, tmp_path: Path) -> None:
    stream_on(stack, "1")
    out, png = tmp_path / "flight.mp4", tmp_path / "view.png"
    cli = subprocess.run(
        [sys.executable, "-m", "common.client", "--zenoh", stack.endpoint, "video", "1"]
        + ["--out", str(out), "--snapshot", str(png), "--frames", "45", "--seconds", "30"],
        capture_output=True,
        timeout=40,
        cwd=ROOT,
    )
    assert cli.returncode == 0, cli.stderr.decode()
    done = json.loads(cli.stdout)
    assert done["frames"] == 45 and done["out"] == str(out) and done["snapshot"] == str(png)

    with av.open(str(out)) as mp4:
        video = mp4.streams.video[0]
        assert (video.codec_context.name, video.width, video.height) == ("h264", *SIZE)
        frames = list(mp4.decode(video=0))
        assert video.frames == 45 and len(frames) == 45
        assert frames[0].key_frame
        seconds = float(frames[-1].pts * video.time_base)
        assert 0.5 < seconds < 30  # receive-time stamps: about 44 frame periods, never all at 0
    with av.open(str(png)) as image:
        snap = next(image.decode(video=0))
        assert (snap.width, snap.height) == SIZE
        assert wall_in_view(snap.to_ndarray(format="rgb24")) in WALL_NAMES.values()
