"""A simulated Tello's video: render the true pose, encode H.264 with PyAV, cut it into datagrams.

As a Tello does: a raw Annex-B stream (SPS and PPS in front of every key
frame), each frame cut into datagrams of at most 1460 bytes whose last one
is shorter, sent to port 11111 of the address that sent `command`. The
encoder is libx264 when PyAV's FFmpeg has it (its wheels do), else the
H.264 encoder FFmpeg picks, set for low latency: no B-frames, no lookahead,
one thread, a key frame every `gop` frames.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np

from services.sim.scene import Camera, Pose, Room, Scenery

log = logging.getLogger(__name__)

MAX_DATAGRAM = 1460


@dataclass(frozen=True)
class CameraParams:
    width: int = 960
    height: int = 720
    fps: float = 30.0
    gop: int = 30  # frames from one key frame to the next
    room: Room = Room()
    scenery: Scenery = Scenery()  # the map's pads and obstacles


def encoder_name() -> Literal["libx264", "h264"]:
    import av.error

    try:
        av.codec.Codec("libx264", "w")
    except av.error.FFmpegError:
        return "h264"
    return "libx264"


def packetize(au: bytes, size: int = MAX_DATAGRAM) -> list[bytes]:
    """Datagrams of one access unit; the last is always short, so the receiver sees the frame end.

    An access unit of a multiple of `size` bytes gets one zero byte appended
    (a trailing_zero_8bits of Annex B, which decoders ignore).
    """
    if len(au) % size == 0:
        au += b"\x00"
    return [au[i : i + size] for i in range(0, len(au), size)]


class Encoder:
    """H.264 encoding of yuv420p frames; one per streaming drone."""

    def __init__(self, width: int, height: int, fps: float, gop: int):
        # PyAV (FFmpeg) is imported by the first camera that starts: a sim that never gets `streamon`
        # starts as fast as before (services must reach their signal handlers quickly, even loaded).
        import av

        name = encoder_name()
        ctx = av.CodecContext.create(name, "w")
        ctx.width, ctx.height = width, height
        ctx.pix_fmt = "yuv420p"
        rate = Fraction(fps).limit_denominator(1001)
        ctx.framerate = rate
        ctx.time_base = 1 / rate
        ctx.gop_size = gop
        ctx.max_b_frames = 0
        ctx.thread_count = 1  # ten drones' encoders share two cores; threads would only add latency
        if name == "libx264":
            ctx.options = {"preset": "ultrafast", "tune": "zerolatency"}
        ctx.open()
        self.ctx = ctx
        self.pts = 0

    def encode(self, yuv: np.ndarray) -> list[bytes]:
        import av

        frame = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
        frame.pts = self.pts
        self.pts += 1
        return [bytes(p) for p in self.ctx.encode(frame)]

    def close(self) -> None:
        import av.error

        try:
            self.ctx.encode(None)  # flush; nothing is waiting without B-frames or lookahead
        except av.error.FFmpegError:
            pass


class DroneCamera:
    """One drone's camera: on between `start` and `stop`; `frame` gives the datagrams of the next frame."""

    def __init__(self, drone_id: str, params: CameraParams, camera: Camera):
        self.drone_id = drone_id
        self.params = params
        self.camera = camera
        self.encoder: Encoder | None = None
        self.frames = 0
        self._last: tuple[Pose, np.ndarray] | None = (
            None  # the renderer is pure: a still drone's frame is kept
        )

    def picture(self, pose: Pose) -> np.ndarray:
        """The rendered frame for `pose`: the last one again when the drone has not moved."""
        if self._last is None or self._last[0] != pose:
            self._last = (pose, self.camera.render(pose))
        return self._last[1]

    @property
    def on(self) -> bool:
        return self.encoder is not None

    def start(self) -> None:
        if self.encoder is None:
            p = self.params
            self.encoder = Encoder(p.width, p.height, p.fps, p.gop)
            log.info("drone %s: video on, %dx%d at %g fps", self.drone_id, p.width, p.height, p.fps)

    def stop(self) -> None:
        if self.encoder is not None:
            self.encoder.close()
            self.encoder = None
            self._last = None
            log.info("drone %s: video off after %d frames", self.drone_id, self.frames)

    def frame(self, pose: Pose) -> list[bytes]:
        if self.encoder is None:
            return []
        self.frames += 1
        out: list[bytes] = []
        for au in self.encoder.encode(self.picture(pose)):
            out += packetize(au)
        return out


class Cameras:
    """Every drone's camera, one shared renderer (same size and room), frames spread over the period."""

    def __init__(self, ids: list[str], params: CameraParams):
        self.params = params
        self.period = 1.0 / params.fps
        camera = Camera(params.width, params.height, params.room, scenery=params.scenery)
        self.drones = [DroneCamera(i, params, camera) for i in ids]
        self.next_due = [float("inf")] * len(ids)

    def set_on(self, index: int, on: bool, now: float) -> None:
        cam = self.drones[index]
        if on and not cam.on:
            cam.start()
            # Staggered like real drones, so a fleet's frames are not rendered in one burst.
            self.next_due[index] = now + self.period * index / len(self.drones)
        elif not on and cam.on:
            cam.stop()
            self.next_due[index] = float("inf")

    def due(self, now: float) -> list[int]:
        return [i for i, t in enumerate(self.next_due) if t <= now]

    def frame(self, index: int, pose: Pose, now: float) -> list[bytes]:
        nxt = self.next_due[index] + self.period
        self.next_due[index] = nxt if nxt > now else now + self.period  # fell behind: skip, do not burst
        return self.drones[index].frame(pose)

    def next_time(self) -> float:
        return min(self.next_due, default=float("inf"))

    def close(self) -> None:
        for cam in self.drones:
            cam.stop()
