"""The camera stream's consumer side: decode tello/<id>/video samples, remux them into MP4, write PNGs.

Every sample is one access unit (common.models.VideoFrame). A consumer
starts at a key frame (it carries the SPS and PPS) and, when the sequence
numbers show a gap, waits for the next key frame again, so that it never
decodes a frame whose reference frames it did not get.
"""

from __future__ import annotations

import io
import logging
from fractions import Fraction
from pathlib import Path

import av
import av.error
import numpy as np

from common.models import VideoFrame

log = logging.getLogger(__name__)

MP4_TIME_BASE = Fraction(1, 90000)


class Gate:
    """Lets frames through from a key frame on, and closes at a sequence gap until the next key frame."""

    def __init__(self) -> None:
        self.next_seq: int | None = None
        self.gaps = 0

    def admit(self, frame: VideoFrame) -> bool:
        if self.next_seq is not None and frame.seq != self.next_seq:
            self.gaps += 1
            self.next_seq = None
        if self.next_seq is None and not frame.key:
            return False
        self.next_seq = frame.seq + 1
        return True


class Decoder:
    """H.264 access units -> RGB frames (height, width, 3) uint8, as djitellopy's frame reader gives."""

    def __init__(self) -> None:
        self.gate = Gate()
        self.ctx = av.CodecContext.create("h264", "r")
        self.admitted = 0  # access units given to the decoder
        self.errors = 0

    def decode(self, frame: VideoFrame) -> list[np.ndarray]:
        if not self.gate.admit(frame):
            return []
        self.admitted += 1
        try:
            return [f.to_ndarray(format="rgb24") for f in self.ctx.decode(av.Packet(frame.data))]
        except av.error.FFmpegError as exc:
            self.errors += 1
            log.warning("drone %s: frame %d not decodable: %s", frame.id, frame.seq, exc)
            return []


class Mp4Writer:
    """Remuxes access units into an MP4 file without re-encoding; timestamps from the receive times."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.gate = Gate()
        self.frames = 0
        self._out: av.container.OutputContainer | None = None
        self._stream: av.VideoStream | None = None
        self._t0 = 0.0
        self._last_pts = -1

    def write(self, frame: VideoFrame) -> bool:
        """Add one access unit; False while waiting for a key frame (or after a gap)."""
        if not self.gate.admit(frame):
            return False
        if self._out is None:
            self._open(frame)
        assert self._out is not None and self._stream is not None
        pts = max(round((frame.recv_time - self._t0) / MP4_TIME_BASE), self._last_pts + 1)
        self._last_pts = pts
        packet = av.Packet(frame.data)
        packet.stream = self._stream
        packet.time_base = MP4_TIME_BASE
        packet.pts = packet.dts = pts
        packet.is_keyframe = frame.key
        self._out.mux(packet)
        self.frames += 1
        return True

    def _open(self, first: VideoFrame) -> None:
        # The stream's parameters (size, SPS/PPS as extradata) from the first key frame itself.
        with av.open(io.BytesIO(first.data), format="h264") as probe:
            template = probe.streams.video[0]
            self._out = av.open(str(self.path), "w", format="mp4")
            self._stream = self._out.add_stream_from_template(template)
        self._stream.time_base = MP4_TIME_BASE
        self._t0 = first.recv_time

    def close(self) -> None:
        if self._out is not None:
            self._out.close()
            self._out = None


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    """One RGB frame as a PNG file (FFmpeg's PNG encoder, so no imaging library is needed)."""
    height, width = rgb.shape[:2]
    ctx = av.CodecContext.create("png", "w")
    ctx.width, ctx.height = width, height
    ctx.pix_fmt = "rgb24"
    ctx.time_base = Fraction(1, 1)
    packets = ctx.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24"))
    packets += ctx.encode(None)
    Path(path).write_bytes(b"".join(bytes(p) for p in packets))
