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
from common.liveliness import alive_keys
from common.service import BackgroundSession
from common.session import guarded, put_bytes
from services.recorder.archive import Outgoing, Pacer, Record, to_outgoing, to_record
from services.recorder.config import RecorderConfig
from services.recorder.reader import read_recording, recorded_keys
from services.recorder.writer import FlightWriter

log = logging.getLogger(__name__)

TICK_S = 0.1
# The services that act on what a drone's keys carry: the driver flies its cmd, the sim takes its faults.
ACTING_SERVICES = ("driver", "sim")
LIVELINESS_TIMEOUT_S = 2.0


class RecorderNode:
    """One subscriber on `tello/**` (or one per drone given) once the background session opens; the
    writer behind one lock."""

    def __init__(self, cfg: RecorderConfig, zenoh_arg: str | None, ids: list[str] | None = None):
        self.writer = FlightWriter(cfg)
        self._lock = threading.Lock()  # Zenoh calls back on several threads
        self._keys = [keys.drone_keys(i) for i in ids] if ids else [keys.fleet()]
        self._subs: list[zenoh.Subscriber] = []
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
        on_sample = guarded("recorder", self._on_sample)
        self._subs = [session.declare_subscriber(key, on_sample) for key in self._keys]

    def _undeclare(self, session: zenoh.Session) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs = []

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


class ReplayRefused(Exception):
    """The replay would put a recording onto a drone that is live on this router."""


def target_ids(plan: ReplayPlan) -> set[str]:
    """The drone ids the plan's messages go to, renames applied (the fleet's keys are no drone's)."""
    ids = {keys.drone_id_of(key) for path in plan.files for key in recorded_keys(path)} - {keys.FLEET}
    return {plan.rename.get(i, i) for i in ids}


def mission_live(session: zenoh.Session) -> bool:
    """Whether a mission service is live: a recorded `abort` on the fleet's keys would stop its mission."""
    return bool(alive_keys(session, keys.alive(keys.ANY, "mission"), LIVELINESS_TIMEOUT_S))


def refuse_live_targets(plan: ReplayPlan, session: zenoh.Session) -> None:
    """ReplayRefused if a target id has a live driver or sim: its recorded commands would be flown
    again, its recorded faults injected, and its state and poses would mix with the live ones."""
    targets = target_ids(plan)
    live: dict[str, list[str]] = {}
    for service in ACTING_SERVICES:
        for key in alive_keys(session, keys.alive(keys.ANY, service), LIVELINESS_TIMEOUT_S):
            drone = keys.drone_id_of(key)
            if drone in targets:
                live.setdefault(drone, []).append(service)
    if live:
        which = ", ".join(f"{d} ({' and '.join(s)})" for d, s in sorted(live.items()))
        example = sorted(live)[0]
        raise ReplayRefused(
            f"live on this router: drone {which}; the replay would fly the recorded commands again and mix "
            f"old state with the live one: replay under another id, e.g. --as {example}=r{example}"
        )


def outgoing(plan: ReplayPlan, without_fleet: bool = False) -> Iterable[Outgoing]:
    """The recording's messages in file order, filtered and renamed as the plan asks (`without_fleet`:
    the fleet's keys, tello/fleet/..., left out)."""
    for path in plan.files:
        for stored in read_recording(path):
            parsed = keys.parse(stored.key)
            if plan.only and parsed.suffix not in plan.only:
                continue
            if without_fleet and parsed.drone_id == keys.FLEET:
                continue
            renamed = plan.rename.get(parsed.drone_id)
            key = stored.key if renamed is None else keys.retarget(stored.key, renamed)
            yield to_outgoing(stored.form, key, stored.data, stored.log_time_ns)


def replay(plan: ReplayPlan, zenoh_arg: str | None, stop: threading.Event) -> int:
    """Put every planned message at its pace; returns how many were put. ReplayRefused, before
    anything is put, if a drone it would go to is live."""
    with BackgroundSession(zenoh_arg, "replay") as bg:
        session = bg.wait(stop)
        if session is None:
            return 0
        refuse_live_targets(plan, session)
        without_fleet = mission_live(session)
        if without_fleet:
            log.warning(
                "replay: a mission service is live: the recording's tello/fleet/... keys are left out"
            )
        sent = 0
        pacer: Pacer | None = None
        start = time.monotonic()
        for out in outgoing(plan, without_fleet):
            if pacer is None:
                pacer = Pacer(plan.speed, out.log_time_ns)
            wait = pacer.due_in(out.log_time_ns, time.monotonic() - start)
            if (wait > 0 and stop.wait(wait)) or stop.is_set():
                break
            put_bytes(session, out.key, out.payload, zenoh.Encoding(out.encoding))
            sent += 1
        log.info("replayed %d message(s) from %s", sent, ", ".join(str(p) for p in plan.files))
        return sent
