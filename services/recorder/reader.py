"""Reading a recording back with the `mcap` reader, a killed recorder's file included.

The stream reader walks the file record by record, so a file without its summary (the recorder
was killed) is read up to its last complete chunk; the cut-off chunk ends the file.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Stored:
    topic: str
    key: str
    form: str
    data: bytes
    log_time_ns: int


def read_recording(path: Path) -> Iterator[Stored]:
    """Every message of the file in file order (the order the recorder received them)."""
    channels: dict[int, Channel] = {}
    count = 0
    with open(path, "rb") as f:
        records = StreamReader(f, skip_magic=False).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except (McapError, EOFError, struct.error) as exc:
                log.warning("%s: cut off after %d messages (%s): the rest is lost", path, count, exc)
                return
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels[record.channel_id]
                count += 1
                yield Stored(
                    ch.topic,
                    ch.metadata.get("key", ch.topic),
                    ch.metadata.get("form", "json"),
                    record.data,
                    record.log_time,
                )


def recorded_keys(path: Path) -> set[str]:
    """The Zenoh keys the file holds messages of: from its summary, or, for a killed recorder's file
    that has none, from a walk through its records."""
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except (McapError, EOFError, struct.error, OSError):
            summary = None
    if summary is not None:
        return {ch.metadata.get("key", ch.topic) for ch in summary.channels.values()}
    return {stored.key for stored in read_recording(path)}
