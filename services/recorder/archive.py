"""The pure core of the recorder: how a Zenoh sample becomes an MCAP message and back, and when files rotate.

Theory of operation:
- Every sample on `tello/**` is kept. A msgpack or JSON object is stored as JSON (MCAP message
  encoding `json`) on the topic named by its key, with the JSON schema of the project's model for
  that key where there is one, so the file opens in Foxglove with every field plottable. Any other
  payload (SDK text commands, `start`/`stop`) is stored as `{"text": ...}` on `<key>:text`.
- A msgpack object with binary fields (the camera's access units on `tello/<id>/video`) is stored
  as its msgpack bytes unchanged (MCAP message encoding `msgpack`, with its model's JSON schema):
  JSON has no bytes, and a camera stream must come back bit for bit.
- A message's log time is the data's own time (`recv_time` of a state frame, `t` of the rest), or
  the recorder's clock for a payload without one.
- Replay turns JSON back into msgpack (the project's stream encoding, which every service reads),
  puts msgpack as it was kept and text back as text, in file order; pacing follows the log times.
- A file is closed and a new one begun when it reaches max bytes or max age; files beyond the
  newest `keep` are deleted.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import msgpack
from pydantic import BaseModel

from common import codec, keys
from common.models import (
    Command,
    DriverStatus,
    Event,
    Pose,
    RrnRoute,
    RrnStatus,
    SimTruth,
    StateFrame,
    VideoFrame,
)

JSON_FORM = "json"
MSGPACK_FORM = "msgpack"
TEXT_FORM = "text"
TEXT_SUFFIX = ":text"
TEXT_ENCODING = "text/plain"

# The model of each key's payload, by the part of the key after the drone id.
_MODELS: dict[str, type[BaseModel]] = {
    "state": StateFrame,
    "cmd": Command,
    "events": Event,
    "twin/pose": Pose,
    "sim/truth": SimTruth,
    "driver/status": DriverStatus,
    "rrn/status": RrnStatus,
    "rrn/route": RrnRoute,
    "video": VideoFrame,
}


def model_of(key: str) -> type[BaseModel] | None:
    return _MODELS.get(keys.parse(key).suffix)


@dataclass(frozen=True)
class Record:
    """One message as the MCAP file keeps it."""

    topic: str
    form: str  # JSON_FORM or TEXT_FORM
    key: str
    data: bytes  # JSON, or the payload itself in MSGPACK_FORM
    log_time_ns: int


def to_record(key: str, payload: bytes, now: float) -> Record:
    """A sample as an MCAP message; `now` stamps a payload that carries no time of its own."""
    try:
        obj = codec.decode_obj(payload)
    except codec.DecodeError:
        obj = None
    if isinstance(obj, dict) and any(isinstance(v, bytes) for v in obj.values()):
        return Record(key, MSGPACK_FORM, key, payload, _ns(_data_time(obj, now)))
    if isinstance(obj, dict):
        return Record(key, JSON_FORM, key, json.dumps(obj).encode(), _ns(_data_time(obj, now)))
    text = payload.decode("utf-8", errors="replace")
    return Record(key + TEXT_SUFFIX, TEXT_FORM, key, json.dumps({"text": text}).encode(), _ns(now))


def _data_time(obj: dict[object, object], now: float) -> float:
    for name in ("recv_time", "t"):
        v = obj.get(name)
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0:
            return float(v)
    return now


def _ns(t: float) -> int:
    return int(round(t * 1e9))


@dataclass(frozen=True)
class Outgoing:
    """A recorded message ready to put on Zenoh again."""

    key: str
    payload: bytes
    encoding: str
    log_time_ns: int


def to_outgoing(form: str, key: str, data: bytes, log_time_ns: int) -> Outgoing:
    if form == MSGPACK_FORM:
        return Outgoing(key, data, codec.MSGPACK, log_time_ns)
    obj = json.loads(data)
    if form == TEXT_FORM:
        return Outgoing(key, str(obj["text"]).encode(), TEXT_ENCODING, log_time_ns)
    return Outgoing(key, msgpack.packb(obj, use_bin_type=True), codec.MSGPACK, log_time_ns)


@dataclass(frozen=True)
class Rotation:
    max_bytes: int
    max_age_s: float

    def due(self, size: int, opened_at: float, now: float) -> bool:
        return size >= self.max_bytes or now - opened_at >= self.max_age_s


def expired(files: list[Path], keep: int) -> list[Path]:
    """The files to delete so that the newest `keep` remain (names sort by start time)."""
    ordered = sorted(files)
    return ordered[: max(0, len(ordered) - keep)]


@dataclass(frozen=True)
class Pacer:
    """When each message is due: at its log time's offset from the first, divided by `speed` (0: at once)."""

    speed: float
    first_ns: int

    def due_in(self, log_time_ns: int, elapsed_s: float) -> float:
        if self.speed <= 0:
            return 0.0
        return (log_time_ns - self.first_ns) / 1e9 / self.speed - elapsed_s
