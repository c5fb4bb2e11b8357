"""Test helpers: free ports, private loopback addresses, processes stopped by pid, Zenoh collectors."""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Generic, TypeVar

import zenoh
from pydantic import BaseModel

from common import codec

T = TypeVar("T")
M = TypeVar("M", bound=BaseModel)

ROOT = Path(__file__).resolve().parents[1]

# Tests put with BLOCK so that a loaded machine delays their messages instead of dropping them.
BLOCK = zenoh.CongestionControl.BLOCK


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def private_loopback_base() -> str:
    """A random 127.X.Y.1 base address, so that concurrent tests never share a UDP address."""
    return f"127.{random.randint(100, 250)}.{random.randint(0, 255)}.1"


def wait_until(
    predicate: Callable[[], T | None], timeout: float, interval: float = 0.02, what: str = "condition"
) -> T:
    """Poll `predicate` until it returns something truthy; AssertionError after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            os.kill(self.popen.pid, sig)

    def stop(self, timeout: float = 8.0) -> int | None:
        """SIGTERM, then SIGKILL after `timeout`; returns the exit code."""
        if self.alive():
            self.popen.send_signal(signal.SIGCONT)
            self.popen.terminate()
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5)
        return self.popen.returncode


@dataclass
class Processes:
    """Starts service processes and stops every one of them by pid at teardown, even on failure."""

    log_dir: Path
    procs: list[Proc] = field(default_factory=list)

    def start(self, name: str, *argv: str, env: dict[str, str] | None = None) -> Proc:
        log_path = self.log_dir / f"{name}-{len(self.procs)}.log"
        out = open(log_path, "wb")
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        popen = subprocess.Popen(
            [sys.executable, *argv],
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=full_env,
            start_new_session=True,
        )
        out.close()
        proc = Proc(name, popen, log_path)
        self.procs.append(proc)
        return proc

    def service(self, module: str, *args: str, env: dict[str, str] | None = None) -> Proc:
        """Start `python -m <module> args...`."""
        return self.start(module.rsplit(".", 1)[-1], "-m", module, *args, env=env)

    def stop_all(self) -> None:
        for proc in reversed(self.procs):
            try:
                proc.stop()
            except Exception:
                proc.popen.kill()

    def dump_logs(self) -> str:
        return "\n".join(
            f"----- {p.name} (pid {p.popen.pid}, rc {p.popen.poll()}) -----\n{p.log()[-4000:]}"
            for p in self.procs
        )


def start_router(procs: Processes, port: int | None = None, *extra: str) -> str:
    """Start tello-router on a free (or given) port; return its endpoint once it accepts connections."""
    port = port or free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    procs.service("deploy.router", "--listen", endpoint, *extra)
    wait_for_port(port, 15.0)
    return endpoint


def wait_for_port(port: int, timeout: float) -> None:
    def accepts() -> bool:
        with socket.socket() as s:
            s.settimeout(0.2)
            return s.connect_ex(("127.0.0.1", port)) == 0

    wait_until(accepts, timeout, interval=0.05, what=f"tcp port {port}")


def client_config(endpoint: str) -> zenoh.Config:
    from common.session import make_config

    return make_config(endpoint)


class Collector(Generic[M]):
    """Subscribes to a key and keeps every decoded message (undecodable ones are counted)."""

    def __init__(self, session: zenoh.Session, key: str, model: type[M]):
        self.model = model
        self.items: list[M] = []
        self.bad = 0
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        try:
            msg = codec.decode(sample.payload.to_bytes(), self.model)
        except codec.DecodeError:
            self.bad += 1
            return
        with self._lock:
            self.items.append(msg)

    def snapshot(self) -> list[M]:
        with self._lock:
            return list(self.items)

    def last(self) -> M | None:
        with self._lock:
            return self.items[-1] if self.items else None

    def wait_for(self, predicate: Callable[[M], bool], timeout: float, what: str = "message") -> M:
        def find() -> M | None:
            for item in self.snapshot():
                if predicate(item):
                    return item
            return None

        return wait_until(find, timeout, what=what)

    def close(self) -> None:
        self._sub.undeclare()


def get_one(session: zenoh.Session, selector: str, model: type[M], timeout: float = 3.0) -> list[M]:
    """z_get `selector` and decode every OK reply into `model`."""
    out: list[M] = []
    for reply in session.get(selector, timeout=timeout):
        if reply.ok is not None:
            out.append(codec.decode(reply.ok.payload.to_bytes(), model))
    return out
