"""The one /proc sampler: CPU time and resident memory of a process, once or over a window, and its
CPU by kind of thread (Python's, and Zenoh's runtime threads by the name each pool gives its own)."""

from __future__ import annotations

import os
import re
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


def thread_ticks(pid: int) -> dict[int, tuple[str, int]]:
    """Each live thread's (kind, utime + stime): the kind is its name without a trailing number, so
    Zenoh's pools come out as rx, tx, net, acc, app and every Python thread as the executable's name."""
    out: dict[int, tuple[str, int]] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            comm = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
            fields = Path(f"/proc/{pid}/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # ended meanwhile
        out[int(tid)] = (re.sub(r"[-_]?\d+$", "", comm) or comm, int(fields[11]) + int(fields[12]))
    return out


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
    # Per process, its CPU % by kind of thread (thread_ticks); a thread that ended within the window
    # is missing from it, so the kinds can sum to less than cpu_percent.
    threads: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass
class ProcSampler:
    """CPU % (of one core) and peak RSS of named pids, from /proc, over a window."""

    pids: dict[str, int]
    interval: float = 0.5
    _t0: float = 0.0
    _ticks0: dict[str, int] = field(default_factory=dict)
    _threads0: dict[str, dict[int, tuple[str, int]]] = field(default_factory=dict)
    _rss: dict[str, int] = field(default_factory=dict)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def __enter__(self) -> ProcSampler:
        self._t0 = time.monotonic()
        self._ticks0 = {n: cpu_ticks(p) or 0 for n, p in self.pids.items()}
        self._threads0 = {n: thread_ticks(p) for n, p in self.pids.items()}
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
        threads = {name: self._by_kind(name, pid, wall) for name, pid in self.pids.items()}
        return Usage(cpu, {n: round(kb / 1024.0, 1) for n, kb in self._rss.items()}, threads)

    def _by_kind(self, name: str, pid: int, wall: float) -> dict[str, float]:
        before = self._threads0.get(name, {})
        ticks: dict[str, int] = {}
        for tid, (kind, now) in thread_ticks(pid).items():
            ticks[kind] = ticks.get(kind, 0) + now - before.get(tid, (kind, 0))[1]
        return {
            k: round(100.0 * t / CLK_TCK / wall, 1) for k, t in sorted(ticks.items(), key=lambda kv: -kv[1])
        }
