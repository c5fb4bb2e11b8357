"""./deploy/run_all.sh as a child process: the user's whole stack under its supervisor, on a private port
and private loopback addresses, with the pids its output reports."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

from tests.support.net import free_tcp_port, private_loopback_base
from tests.support.processes import ROOT

STARTED = re.compile(r"started (\w+) \(pid (\d+)\)")


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def send(pid: int | None, sig: int) -> None:
    """Signal `pid` if there is one and it still exists."""
    if pid is None:
        return
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


class RunAll:
    """One ./deploy/run_all.sh on `port` (a free one by default) with `flags`; its output and pids."""

    def __init__(self, tmp: Path, *flags: str, port: int | None = None):
        self.port = port or free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.out_path = tmp / f"run_all-{self.port}-{time.monotonic_ns()}.out"
        self.log_dir = tmp / "logs"
        out = open(self.out_path, "wb")
        argv = [
            "bash",
            str(ROOT / "deploy" / "run_all.sh"),
            "--port",
            str(self.port),
            "--log-dir",
            str(self.log_dir),
            "--sim-ip",
            private_loopback_base(),
            "--local-ip",
            private_loopback_base(),
            "--viz-port",
            str(free_tcp_port()),
            *flags,
        ]
        self.popen = subprocess.Popen(
            argv,
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        out.close()

    def output(self) -> str:
        return self.out_path.read_text(errors="replace")

    def started(self) -> list[tuple[str, int]]:
        """(service, pid) of every start the supervisor reported, in order."""
        return [(name, int(pid)) for name, pid in STARTED.findall(self.output())]

    def pids(self, name: str) -> list[int]:
        return [pid for n, pid in self.started() if n == name]

    def pid(self, name: str) -> int | None:
        """The pid of `name`'s latest start."""
        pids = self.pids(name)
        return pids[-1] if pids else None

    def gave_up(self) -> list[str]:
        """The supervisor's lines about a service it gave up on or could not start."""
        return [
            line for line in self.output().splitlines() if "giving up" in line or "refused to start" in line
        ]

    def stop(self, timeout: float = 15.0) -> None:
        """SIGTERM, as a user's Ctrl-C: the supervisor lands the drones and stops every child by pid.
        Children a test stopped are continued first; anything left after `timeout` is killed. Only each
        service's latest pid is signalled: an earlier one has exited, and its number may be another's now."""
        latest = {name: pid for name, pid in self.started()}
        if self.popen.poll() is None:
            for pid in latest.values():
                send(pid, signal.SIGCONT)  # a stopped child could not stop
            os.kill(self.popen.pid, signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
        for pid in latest.values():
            if alive(pid):
                send(pid, signal.SIGKILL)
