"""A benchmark's private stack: router and services as child processes on private loopback bases.

The one place a benchmark gets its stack from. Benchmarks never touch the
defaults of ./deploy/run_all.sh (tcp/127.0.0.1:7447, 127.0.1.x, 127.0.2.x):
the router listens on a free port and every UDP address comes from a random
private 127.X.Y.Z base, so a running stack is not disturbed. A service of the
stack is started with `start_service(name)`, on the command line
deploy/wiring.py gives it (through tests/support's Stack, the tests' copy of
the same wiring); processes go through tests/support's process manager
(stopped by pid).
"""

from __future__ import annotations

import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import zenoh

from deploy.wiring import processes
from tests import support
from tests.support import Processes, free_tcp_port, start_router, wait_alive

ROOT = Path(__file__).resolve().parents[1]

__all__ = [
    "ROOT",
    "Bases",
    "Stack",
    "open_session",
    "private_bases",
    "publish_streams",
    "ready_child",
    "wait_alive",
]


@dataclass(frozen=True)
class Bases:
    """Private loopback bases: the drones (sim or fake drone) and the driver's local addresses."""

    sim: str
    driver: str


def private_bases() -> Bases:
    """Two random bases in different 127.X.0.0/16 ranges, each with room for 254 * 4 drones."""
    a, b = random.sample(range(30, 99), 2)  # tests use 127.100-250.*.*; run_all.sh uses 127.0.*.*
    return Bases(sim=f"127.{a}.{random.randint(0, 250)}.1", driver=f"127.{b}.{random.randint(0, 250)}.1")


# The services' own defaults, written out because tests/support's Stack turns the sim's noise off.
BENCH_SECTIONS: dict[str, dict[str, object]] = {"sim": {"noise": True}}


class Stack:
    """Router and services as child processes for drones `ids`, every one stopped by pid when the block ends.

    `config` holds stack TOML sections (as deploy/run_all.sh's --config) over the services' defaults."""

    def __init__(
        self,
        name: str,
        ids: Sequence[str] = ("1",),
        bases: Bases | None = None,
        config: dict[str, dict[str, object]] | None = None,
    ):
        self._tmp = tempfile.TemporaryDirectory(prefix=f"bench-{name}-")
        self.procs = Processes(Path(self._tmp.name))
        self.endpoint = ""
        self.ids = list(ids)
        self.bases = bases or private_bases()
        self.sections = {**BENCH_SECTIONS, **(config or {})}
        self._wired: support.Stack | None = None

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

    @property
    def wired(self) -> support.Stack:
        """The stack's wiring on this router and these bases: addresses, ports, directories, the TOML."""
        if self._wired is None:
            assert self.endpoint, "start the router first"
            self._wired = support.Stack(
                self.procs,
                self.endpoint,
                Path(self._tmp.name) / "stack",
                self.sections,
                self.ids,
                sim_base=self.bases.sim,
                local_base=self.bases.driver,
            )
        return self._wired

    def start_service(
        self, name: str, *extra: str, ids: Sequence[str] | None = None, env: dict[str, str] | None = None
    ) -> int:
        """Start service `name` (sim, driver, twin, rrn, viz, recorder) as run_all.sh does, for drones
        `ids` (the stack's by default), plus `extra` flags (later flags win), in `env` (e.g. a baseline's
        code, bench/baseline.py); returns the pid."""
        return self.wired.service(name, "--log-level", "WARNING", *extra, ids=ids, env=env).popen.pid

    def start_sliced(self, name: str, procs: int, env: dict[str, str] | None = None) -> None:
        """Start service `name` as run_all.sh --procs does: `procs` processes (name.1 .. name.N), each
        serving its slice of the stack's drones; one process, named `name`, for procs 1."""
        layout = replace(self.wired.layout(self.ids), procs=procs)
        for proc_name, argv in processes(name, layout, self.endpoint):
            self.procs.start(proc_name, *argv[1:], "--log-level", "WARNING", env=env)

    def service(self, module: str, *args: str) -> int:
        """Start `python -m module args... --zenoh <router>` (a module the stack's wiring does not
        know, or a command line of its own); returns the pid."""
        proc = self.procs.service(module, *args, "--zenoh", self.endpoint, "--log-level", "WARNING")
        return proc.popen.pid

    def start_relay(self, name: str, *args: str) -> int:
        """Start bench/zenoh_relay.py (a latency bench's floor) on the stack's router with `args`;
        returns the pid."""
        return self.procs.start(
            name, str(ROOT / "bench" / "zenoh_relay.py"), "--zenoh", self.endpoint, *args
        ).popen.pid

    def pids(self) -> dict[str, int]:
        return {p.name: p.popen.pid for p in self.procs.procs if p.alive()}

    def check_alive(self) -> None:
        dead = [p for p in self.procs.procs if not p.alive()]
        if dead:
            raise RuntimeError(f"{', '.join(p.name for p in dead)} exited early:\n{self.procs.dump_logs()}")


def open_session(endpoint: str) -> zenoh.Session:
    from common.session import make_config

    return zenoh.open(make_config(endpoint))


READY = "ready"


def publish_streams(
    session: zenoh.Session, keys: Sequence[str], rate_hz: float, seconds: float, payload: bytes
) -> None:
    """Put `payload` on each of `keys` once a period for `seconds`, as a fleet's streams come."""
    pubs = [session.declare_publisher(k) for k in keys]
    end = time.monotonic() + seconds
    while (start := time.monotonic()) < end:
        for pub in pubs:
            pub.put(payload)
        time.sleep(max(0.0, 1.0 / rate_hz - (time.monotonic() - start)))
    for pub in pubs:
        pub.undeclare()


@contextmanager
def ready_child(script: str, *args: str) -> Iterator[subprocess.Popen[str]]:
    """`python script args...` with text pipes, once it has printed READY on its first line (a bench's
    measured half in a process of its own); killed at the end if it is still running."""
    proc = subprocess.Popen(
        [sys.executable, script, *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != READY:
            raise RuntimeError(f"{Path(script).name} {' '.join(args)}: the child process did not start")
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
