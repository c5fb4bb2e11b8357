"""The MCAP file side of the recorder: the Foxglove SDK's writer, a channel per topic, rotation."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions, MCAPWriter

from services.recorder.archive import JSON_FORM, MSGPACK_FORM, Record, Rotation, expired, model_of
from services.recorder.config import RecorderConfig

log = logging.getLogger(__name__)

PROFILE = "tello-twin"


class FlightWriter:
    """Writes records to rotating MCAP files in `cfg.dir`; not thread-safe (the node holds a lock)."""

    def __init__(self, cfg: RecorderConfig, wall: Callable[[], float] = time.time):
        self.cfg = cfg
        self.wall = wall
        self.rotation = Rotation(int(cfg.max_file_mb * 1024 * 1024), cfg.max_file_s)
        self.context = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._files = 0
        self._last_flush = wall()
        cfg.dir.mkdir(parents=True, exist_ok=True)
        self.path, self._writer, self._opened_at = self._open()

    def _open(self) -> tuple[Path, MCAPWriter, float]:
        now = self.wall()
        self._files += 1
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
        path = self.cfg.dir / f"fleet-{stamp}-{self._files:03d}.mcap"
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd, profile=PROFILE, chunk_size=self.cfg.chunk_kb * 1024
        )
        writer = foxglove.open_mcap(path, context=self.context, writer_options=options)
        log.info("recording to %s", path)
        return path, writer, now

    def write(self, record: Record) -> None:
        channel = self._channels.get(record.topic)
        if channel is None:
            model = model_of(record.key) if record.form in (JSON_FORM, MSGPACK_FORM) else None
            schema: dict[str, object] = (
                model.model_json_schema() if model is not None else {"type": "object", "title": "text"}
            )
            channel = foxglove.Channel(
                record.topic,
                schema=_binary_schema(record.topic, schema) if record.form == MSGPACK_FORM else schema,
                message_encoding=MSGPACK_FORM if record.form == MSGPACK_FORM else None,
                context=self.context,
                metadata={"key": record.key, "form": record.form},
            )
            self._channels[record.topic] = channel
        channel.log(record.data, log_time=record.log_time_ns)

    def tick(self) -> None:
        """Finish the chunk every flush_s, so that a crash loses at most that much; rotate when due."""
        now = self.wall()
        if now - self._last_flush < self.cfg.flush_s:
            return
        self._last_flush = now
        self._writer.flush()
        if self.rotation.due(self.path.stat().st_size, self._opened_at, now):
            self._writer.close()
            self.path, self._writer, self._opened_at = self._open()
            for old in expired(list(self.cfg.dir.glob("fleet-*.mcap")), self.cfg.keep_files):
                old.unlink(missing_ok=True)
                log.info("deleted the old recording %s", old)

    def close(self) -> None:
        self._writer.close()
        log.info("recording closed: %s", self.path)


def _binary_schema(topic: str, schema: dict[str, object]) -> foxglove.Schema:
    """A JSON schema that describes msgpack messages (MCAP names the schema's and the messages' encodings apart)."""
    name = str(schema.get("title", topic))
    return foxglove.Schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
