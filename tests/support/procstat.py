"""The one /proc sampler: CPU time and resident memory of a process, once or over a window."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE_KB = os.sysconf("SC_PAGE_SIZE") // 1024


def cpu_ticks(pid: int) -> int | None:
    """utime + stime (fields 14, 15 of /proc/<pid>/stat), None once the process is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])


def rss_kb(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_KB
    except OSError:
        return None


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process."""
    ticks = cpu_ticks(pid)
    if ticks is None:
        raise AssertionError(f"no /proc/{pid}/stat")
    return ticks / CLK_TCK


def rss_mb(pid: int) -> float:
    kb = rss_kb(pid)
    if kb is None:
        raise AssertionError(f"no resident size for pid {pid}")
    return kb / 1024


@dataclass
class Usage:
    cpu_percent: dict[str, float]  # of one core, averaged over the window
    rss_mb: dict[str, float]  # peak seen


@dataclass
class ProcSampler:
    """CPU % (of one core) and peak RSS of named pids, from /proc, over a window."""

    pids: dict[str, int]
    interval: float = 0.5
    _t0: float = 0.0
    _ticks0: dict[str, int] = field(default_factory=dict)
    _rss: dict[str, int] = field(default_factory=dict)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def __enter__(self) -> ProcSampler:
        self._t0 = time.monotonic()
        self._ticks0 = {n: cpu_ticks(p) or 0 for n, p in self.pids.items()}
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2.0)

    def _sample(self) -> None:
        while True:
            for name, pid in self.pids.items():
                rss = rss_kb(pid)
                if rss is not None:
                    self._rss[name] = max(self._rss.get(name, 0), rss)
            if self._stop.wait(self.interval):
                return

    def usage(self) -> Usage:
        wall = time.monotonic() - self._t0
        cpu = {}
        for name, pid in self.pids.items():
            ticks = cpu_ticks(pid)
            cpu[name] = (
                round(100.0 * (ticks - self._ticks0[name]) / CLK_TCK / wall, 1)
                if ticks is not None
                else float("nan")
            )
        return Usage(cpu, {n: round(kb / 1024.0, 1) for n, kb in self._rss.items()})
