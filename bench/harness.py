"""What every benchmark shares: a private stack of processes, a fake drone, percentiles, /proc sampling, results.

Benchmarks never touch the defaults of ./deploy/run_all.sh (tcp/127.0.0.1:7447,
127.0.1.x, 127.0.2.x): the router listens on a free port and every UDP address
comes from a random private 127.X.Y.Z base, so a running stack is not disturbed.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import random
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from common import codec, keys, sdk
from tests.support import Processes, free_tcp_port, start_router, wait_until

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE_KB = os.sysconf("SC_PAGE_SIZE") // 1024


# ---- addresses --------------------------------------------------------------


@dataclass(frozen=True)
class Bases:
    """Private loopback bases: the drones (sim or fake drone) and the driver's local addresses."""

    sim: str
    driver: str


def private_bases() -> Bases:
    """Two random bases in different 127.X.0.0/16 ranges, each with room for 254 * 4 drones."""
    a, b = random.sample(range(30, 99), 2)  # tests use 127.100-250.*.*; run_all.sh uses 127.0.*.*
    return Bases(sim=f"127.{a}.{random.randint(0, 250)}.1", driver=f"127.{b}.{random.randint(0, 250)}.1")


# ---- processes --------------------------------------------------------------


class Stack:
    """Router and services as child processes, every one stopped by pid when the block ends."""

    def __init__(self, name: str):
        self._tmp = tempfile.TemporaryDirectory(prefix=f"bench-{name}-")
        self.procs = Processes(Path(self._tmp.name))
        self.endpoint = ""

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            self.procs.stop_all()
            if exc_type is not None:
                print(self.procs.dump_logs())
        finally:
            self._tmp.cleanup()

    def router(self) -> str:
        self.endpoint = start_router(self.procs, free_tcp_port())
        return self.endpoint

    def service(self, module: str, *args: str) -> int:
        """Start `python -m module args... --zenoh <router>`; returns the pid."""
        proc = self.procs.service(module, *args, "--zenoh", self.endpoint, "--log-level", "WARNING")
        return proc.popen.pid

    def pids(self) -> dict[str, int]:
        return {p.name: p.popen.pid for p in self.procs.procs if p.alive()}

    def check_alive(self) -> None:
        dead = [p for p in self.procs.procs if not p.alive()]
        if dead:
            raise RuntimeError(f"{', '.join(p.name for p in dead)} exited early:\n{self.procs.dump_logs()}")


def open_session(endpoint: str) -> zenoh.Session:
    from common.session import make_config

    return zenoh.open(make_config(endpoint))


def wait_alive(session: zenoh.Session, drone_ids: Sequence[str], service: str, timeout: float = 30.0) -> None:
    """Wait until every drone's `tello/<id>/alive/<service>` liveliness token is up."""
    wanted = {keys.alive(i, service) for i in drone_ids}

    def all_up() -> bool:
        seen = {
            str(r.ok.key_expr)
            for r in session.liveliness().get(keys.alive(keys.ANY, service), timeout=2.0)
            if r.ok
        }
        return wanted <= seen

    wait_until(all_up, timeout, interval=0.2, what=f"{service} tokens of {len(wanted)} drone(s)")


# ---- fake drone -------------------------------------------------------------

_READS = {
    "battery?": "87",
    "speed?": "100.0",
    "time?": "0s",
    "sdk?": "20",
    "sn?": "0TQZBENCH0001",
    "wifi?": "90",
}


def state_datagram(counter: int) -> bytes:
    """A hovering drone's state line whose `time` and `templ`/`temph` carry `counter` (so a frame can be told apart)."""
    values: dict[str, float] = {
        "pitch": 0,
        "roll": 0,
        "yaw": 0,
        "vgx": 0,
        "vgy": 0,
        "vgz": 0,
        "templ": 60,
        "temph": 62,
        "tof": 90,
        "h": 80,
        "bat": 87,
        "baro": 100.0,
        "time": counter,
        "agx": 0.0,
        "agy": 0.0,
        "agz": -1000.0,
    }
    return sdk.format_state_text(values)


class FakeDrone:
    """A minimal Tello on one loopback address: answers commands, records their arrival, streams state.

    Arrival and send times are taken in this process, on the same clock as the
    benchmark's puts (time.perf_counter_ns), so latencies need no clock sync.
    """

    def __init__(self, ip: str, port: int = 8889, state_port: int = 8890, state_hz: float = 10.0):
        self.ip = ip
        self.state_port = state_port
        self.state_hz = state_hz
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((ip, port))
        self.sock.settimeout(0.2)
        self.arrivals: list[tuple[int, bytes]] = []  # (perf_counter_ns, datagram)
        self.state_sent: dict[int, float] = {}  # counter -> time.time() just after the send
        self._controller: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._serve, daemon=True),
            threading.Thread(target=self._stream, daemon=True),
        ]
        self.streaming = threading.Event()

    def __enter__(self) -> FakeDrone:
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.sock.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.perf_counter_ns()
            self.arrivals.append((now, data))
            text = data.decode("ascii", "replace").strip()
            if text.startswith("rc "):
                continue
            if text == "command":
                self._controller = addr
            reply = _READS.get(text, "ok")
            try:
                self.sock.sendto(reply.encode(), addr)
            except OSError:
                return

    def _stream(self) -> None:
        counter = 0
        period = 1.0 / self.state_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            if self._controller is None or not self.streaming.is_set():
                continue
            counter += 1
            try:
                self.sock.sendto(state_datagram(counter), (self._controller[0], self.state_port))
            except OSError:
                return
            self.state_sent[counter] = time.time()

    def wait_for_command(self, timeout: float = 30.0) -> None:
        wait_until(lambda: self._controller is not None, timeout, what="`command` from the driver")


# ---- statistics -------------------------------------------------------------


def percentiles(values_ms: Sequence[float]) -> dict[str, float]:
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


# ---- /proc sampling ---------------------------------------------------------


def _cpu_ticks(pid: int) -> int | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])  # utime + stime (fields 14, 15 of stat)


def _rss_kb(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_KB
    except OSError:
        return None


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
        self._ticks0 = {n: _cpu_ticks(p) or 0 for n, p in self.pids.items()}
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
                rss = _rss_kb(pid)
                if rss is not None:
                    self._rss[name] = max(self._rss.get(name, 0), rss)
            if self._stop.wait(self.interval):
                return

    def usage(self) -> Usage:
        wall = time.monotonic() - self._t0
        cpu = {}
        for name, pid in self.pids.items():
            ticks = _cpu_ticks(pid)
            cpu[name] = (
                round(100.0 * ((ticks or 0) - self._ticks0[name]) / CLK_TCK / wall, 1)
                if ticks is not None
                else float("nan")
            )
        return Usage(cpu, {n: round(kb / 1024.0, 1) for n, kb in self._rss.items()})


# ---- machine, results, tables ------------------------------------------------


def zenoh_version() -> str:
    """The installed eclipse-zenoh distribution's version (the module itself has no __version__)."""
    return importlib.metadata.version("eclipse-zenoh")


def machine() -> dict[str, object]:
    load = os.getloadavg()
    return {
        "cores": os.cpu_count(),
        "load_avg_1_5_15": [round(x, 2) for x in load],
        "python": platform.python_version(),
        "zenoh": zenoh_version(),
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def write_result(name: str, data: dict[str, object]) -> Path:
    """bench/results/<name>.json, with the machine's description under "machine"."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps({**data, "machine": machine()}, indent=2) + "\n")
    return path


def print_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[object]], left: int = 1) -> None:
    """A plain-text table; the first `left` columns are aligned left, the others right."""
    cells = [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[k]) for r in cells)) if cells else len(h) for k, h in enumerate(headers)]

    def line(values: Sequence[str]) -> str:
        return "  ".join(
            v.ljust(w) if k < left else v.rjust(w) for k, (v, w) in enumerate(zip(values, widths))
        )

    print(f"\n{title}")
    print(line(headers))
    print(line(["-" * w for w in widths]))
    for r in cells:
        print(line(r))


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def decode_all(raw: list[tuple[float, bytes]], model: type) -> list[tuple[float, object]]:
    """Decode (arrival, payload) pairs after the measurement, so callbacks stay cheap while it runs."""
    out = []
    for t, payload in raw:
        try:
            out.append((t, codec.decode(payload, model)))
        except codec.DecodeError:
            continue
    return out


# ---- profiling ----------------------------------------------------------------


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
    runs = {}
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


# ---- plots ------------------------------------------------------------------------


def plot_cdf(name: str, series: dict[str, Sequence[float]], title: str, xlabel: str = "ms") -> Path | None:
    """bench/results/<name>.png: the cumulative distribution of each series (log x), for comparing tails."""
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, values in series.items():
        if not len(values):
            continue
        a = np.sort(np.asarray(values, dtype=float))
        ax.plot(np.clip(a, 1e-3, None), np.arange(1, len(a) + 1) / len(a), label=f"{label} (n={len(a)})")
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction")
    ax.grid(True, which="both", alpha=0.3)
    ax.axhline(0.99, color="grey", lw=0.8, ls=":")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{name}.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
