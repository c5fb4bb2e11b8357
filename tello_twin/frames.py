"""A drone's camera as decoded pictures: `for frame in d.frames(): frame.image` (RGB numpy arrays).

The access units of tello/<id>/video are decoded on a thread of the stream's
own (common.video.Decoder), never on Zenoh's callback threads, which also
carry the drone's commands and answers. Both buffers are bounded: access
units waiting for the decoder (a dropped one is a sequence gap, after which
the decoder waits for the next key frame, so no picture is ever made from
missing references) and decoded pictures waiting for the reader (the oldest
are dropped and counted in `dropped`, as in every stream of tello_twin).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import zenoh

from common import keys
from common.models import VideoFrame
from common.video import Decoder
from tello_twin.streams import Buffered, Stream

log = logging.getLogger(__name__)

UNITS_MAXLEN = 64  # about 2 s of the drone's 30 fps waiting for the decoder
PICTURES_MAXLEN = 8  # a 960x720 picture is 2 MB


@dataclass(frozen=True)
class Picture:
    """One decoded camera frame."""

    id: str
    seq: int  # the access unit's sequence number (VideoFrame.seq)
    recv_time: float  # Unix s, when the driver received it
    image: np.ndarray  # (height, width, 3) uint8 RGB


class Frames(Buffered[Picture]):
    def __init__(
        self,
        session: zenoh.Session,
        drone_id: str,
        maxlen: int = PICTURES_MAXLEN,
        idle_timeout: float | None = None,
        on_close: Callable[[Buffered[Picture]], None] | None = None,
    ):
        super().__init__(maxlen, idle_timeout, on_close)
        self.id = drone_id
        self.decoder = Decoder()
        # The worker ends when this closes; its own idle timeout is the reader's business, not its.
        self._units = Stream(session, keys.video(drone_id), VideoFrame, UNITS_MAXLEN)
        self._worker = threading.Thread(target=self._decode, name=f"frames-{drone_id}", daemon=True)
        self._worker.start()

    @property
    def gaps(self) -> int:
        """Sequence gaps seen (lost on the way or dropped before the decoder); each waits for a key frame."""
        return self.decoder.gate.gaps

    def _decode(self) -> None:
        for unit in self._units:
            for image in self.decoder.decode(unit):
                self._push(Picture(unit.id, unit.seq, unit.recv_time, image))
        log.debug("drone %s: frame decoder ended after %d access units", self.id, self.decoder.admitted)

    def _stop_feeding(self) -> None:
        self._units.close()
        if threading.current_thread() is not self._worker:
            self._worker.join(2.0)
