"""The command log: one CSV file per teleop run, one line per command sent, flushed line by line."""

from __future__ import annotations

import csv
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

HEADER = ("t", "utc", "id", "kind", "command", "token")


class CommandLog:
    """Appends `t,utc,id,kind,command,token` rows; kind is `cmd` (tello/<id>/cmd) or `rrn` (rrn/control)."""

    def __init__(self, log_dir: str | Path, clock: Callable[[], float] = time.time):
        self._clock = clock
        directory = Path(log_dir)
        directory.mkdir(parents=True, exist_ok=True)
        stamp = datetime.fromtimestamp(clock(), UTC).strftime("%Y%m%d-%H%M%S")
        self.path = _unused(directory / f"teleop-{stamp}.csv")
        self._file = open(self.path, "x", newline="", buffering=1)
        self._writer = csv.writer(self._file)
        self._lock = threading.Lock()
        self._writer.writerow(HEADER)
        self._file.flush()

    def write(self, drone_id: str, kind: str, command: str, token: str | None) -> None:
        t = self._clock()
        utc = datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds")
        with self._lock:
            if self._file.closed:
                return
            self._writer.writerow((f"{t:.3f}", utc, drone_id, kind, command, token or ""))
            self._file.flush()

    def close(self) -> None:
        with self._lock:
            self._file.close()


def _unused(path: Path) -> Path:
    n = 1
    candidate = path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return candidate
