"""The Zenoh edges of the recorder: every fleet key into MCAP files, and a recording back onto Zenoh."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from common import keys
from common.service import BackgroundSession
from common.session import guarded, put_bytes
from services.recorder.archive import Outgoing, Pacer, Record, to_outgoing, to_record
from services.recorder.config import RecorderConfig
from services.recorder.reader import read_recording
from services.recorder.writer import FlightWriter

log = logging.getLogger(__name__)

TICK_S = 0.1


class RecorderNode:
    """One subscriber on `tello/**` once the background session opens; the writer behind one lock."""

    def __init__(self, cfg: RecorderConfig, zenoh_arg: str | None):
        self.writer = FlightWriter(cfg)
        self._lock = threading.Lock()  # Zenoh calls back on several threads
        self._sub: zenoh.Subscriber | None = None
        self._bg = BackgroundSession(zenoh_arg, "recorder", on_open=self._declare, on_close=self._undeclare)

    def run(self, stop: threading.Event) -> None:
        """Record until `stop` is set; the writer rotates and flushes on each tick."""
        self._bg.start()
        try:
            while not stop.wait(TICK_S):
                self.tick()
        finally:
            self.close()

    def _declare(self, session: zenoh.Session) -> None:
        self._sub = session.declare_subscriber(keys.fleet(), guarded("recorder", self._on_sample))

    def _undeclare(self, session: zenoh.Session) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.apply(to_record(str(sample.key_expr), sample.payload.to_bytes(), time.time()))

    def apply(self, record: Record) -> None:
        with self._lock:
            self.writer.write(record)

    def tick(self) -> None:
        with self._lock:
            self.writer.tick()

    def close(self) -> None:
        self._bg.close()
        with self._lock:
            self.writer.close()


@dataclass(frozen=True)
class ReplayPlan:
    files: list[Path]
    speed: float = 1.0  # 1: recorded pace; 2: twice as fast; 0: as fast as possible
    only: frozenset[str] = frozenset()  # key suffixes to replay (state, cmd, twin/pose...); empty: all
    rename: dict[str, str] = field(default_factory=dict)  # recorded id -> id to replay under


def outgoing(plan: ReplayPlan) -> Iterable[Outgoing]:
    """The recording's messages in file order, filtered and renamed as the plan asks."""
    for path in plan.files:
        for stored in read_recording(path):
            parsed = keys.parse(stored.key)
            if plan.only and parsed.suffix not in plan.only:
                continue
            renamed = plan.rename.get(parsed.drone_id)
            key = stored.key if renamed is None else keys.retarget(stored.key, renamed)
            yield to_outgoing(stored.form, key, stored.data, stored.log_time_ns)


def replay(plan: ReplayPlan, zenoh_arg: str | None, stop: threading.Event) -> int:
    """Put every planned message at its pace; returns how many were put."""
    with BackgroundSession(zenoh_arg, "replay") as bg:
        session = bg.wait(stop)
        if session is None:
            return 0
        sent = 0
        pacer: Pacer | None = None
        start = time.monotonic()
        for out in outgoing(plan):
            if pacer is None:
                pacer = Pacer(plan.speed, out.log_time_ns)
            wait = pacer.due_in(out.log_time_ns, time.monotonic() - start)
            if (wait > 0 and stop.wait(wait)) or stop.is_set():
                break
            put_bytes(session, out.key, out.payload, zenoh.Encoding(out.encoding))
            sent += 1
        log.info("replayed %d message(s) from %s", sent, ", ".join(str(p) for p in plan.files))
        return sent
