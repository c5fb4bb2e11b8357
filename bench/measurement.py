"""What a benchmark measures with: percentiles, decoding after the run, /proc usage, py-spy profiles."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict, TypeVar

import numpy as np
from pydantic import BaseModel

from common import codec
from tests.support.procstat import ProcSampler, Usage

__all__ = ["Percentiles", "ProcSampler", "Profile", "Usage", "decode_all", "percentiles", "profile", "py_spy"]

M = TypeVar("M", bound=BaseModel)


class Percentiles(TypedDict):
    """A distribution's figures in ms, as every result file holds them."""

    p50: float
    p90: float
    p99: float
    max: float


def percentiles(values_ms: Sequence[float]) -> Percentiles:
    """p50/p90/p99/max of a list of milliseconds, rounded to µs."""
    if not len(values_ms):
        return {"p50": float("nan"), "p90": float("nan"), "p99": float("nan"), "max": float("nan")}
    a = np.asarray(values_ms, dtype=float)
    return {
        "p50": round(float(np.percentile(a, 50)), 3),
        "p90": round(float(np.percentile(a, 90)), 3),
        "p99": round(float(np.percentile(a, 99)), 3),
        "max": round(float(a.max()), 3),
    }


def decode_all(raw: list[tuple[float, bytes]], model: type[M]) -> list[tuple[float, M]]:
    """Decode (arrival, payload) pairs after the measurement, so callbacks stay cheap while it runs."""
    out: list[tuple[float, M]] = []
    for t, payload in raw:
        try:
            out.append((t, codec.decode(payload, model)))
        except codec.DecodeError:
            continue
    return out


@dataclass
class Profile:
    process: str
    samples: int
    self_top: list[tuple[str, float]]  # function, % of samples where it was running itself
    total_top: list[tuple[str, float]]  # project function, % of samples it was on the stack


def py_spy() -> str | None:
    """The py-spy executable next to this Python (dev extra), if installed."""
    exe = Path(sys.executable).with_name("py-spy")
    return str(exe) if exe.exists() else None


def profile(pids: dict[str, int], seconds: float, out_dir: Path, top: int = 8) -> list[Profile]:
    """Sample each pid with py-spy for `seconds` (busy threads only); the functions that take the time."""
    exe = py_spy()
    if exe is None:
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, tuple[Path, subprocess.Popen[bytes]]] = {}
    for name, pid in pids.items():
        raw = out_dir / f"profile_{name}.txt"
        runs[name] = (
            raw,
            subprocess.Popen(
                [
                    exe,
                    "record",
                    "--pid",
                    str(pid),
                    "--duration",
                    str(max(1, int(seconds))),
                    "--rate",
                    "200",
                    "--format",
                    "raw",
                    "--nonblocking",
                    "-o",
                    str(raw),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            ),
        )
    out = []
    for name, (raw, proc) in runs.items():
        proc.wait(seconds + 30)
        if raw.exists():
            out.append(_summarise(name, raw.read_text(), top))
    return out


def _summarise(name: str, collapsed: str, top: int) -> Profile:
    own: dict[str, int] = {}
    inclusive: dict[str, int] = {}
    total = 0
    for line in collapsed.splitlines():
        stack, _, count_text = line.rpartition(" ")
        if not stack or not count_text.isdigit():
            continue
        count = int(count_text)
        total += count
        frames = stack.split(";")
        own[frames[-1]] = own.get(frames[-1], 0) + count
        for frame in set(frames):
            if "services/" in frame or "common/" in frame:
                inclusive[frame] = inclusive.get(frame, 0) + count

    def pct(d: dict[str, int]) -> list[tuple[str, float]]:
        return [
            (f, round(100.0 * c / max(total, 1), 1))
            for f, c in sorted(d.items(), key=lambda kv: -kv[1])[:top]
        ]

    return Profile(name, total, pct(own), pct(inclusive))
