"""The one process manager of the tests: children started with their logs, stopped by pid even on failure."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tests.support.net import free_tcp_port, wait_for_port

ROOT = Path(__file__).resolve().parents[2]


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

    def start(
        self, name: str, *argv: str, env: dict[str, str] | None = None, prefix: Sequence[str] = ()
    ) -> Proc:
        """Start `python argv...`, behind `prefix` (e.g. `ip netns exec NS`) if one is given."""
        log_path = self.log_dir / f"{name}-{len(self.procs)}.log"
        out = open(log_path, "wb")
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        popen = subprocess.Popen(
            [*prefix, sys.executable, *argv],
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


@contextmanager
def stopped_at_the_end(log_dir: Path) -> Iterator[Processes]:
    """A process manager for a module-scoped fixture (the per-test one is conftest's `procs`): its
    children stopped by pid when the block ends, their logs printed when the set-up fails."""
    procs = Processes(log_dir)
    try:
        yield procs
    except BaseException:
        print(procs.dump_logs())
        raise
    finally:
        procs.stop_all()


def run_module(
    module: str,
    *args: str,
    timeout: float = 30.0,
    prefix: Sequence[str] = (),
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """`python -m module args...` from the checkout, behind `prefix`, run to its end with no input and
    its output kept as text: for a command line that must be refused, or a one-shot tool."""
    return subprocess.run(
        [*prefix, sys.executable, "-m", module, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env=None if env is None else {**os.environ, **env},
    )


def start_router(procs: Processes, port: int | None = None, *extra: str) -> str:
    """Start tello-router on a free (or given) port; return its endpoint once it accepts connections."""
    port = port or free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    procs.service("deploy.router", "--listen", endpoint, *extra)
    wait_for_port(port, 15.0)
    return endpoint
