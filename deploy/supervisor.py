"""Generic process supervision: start children, restart a crashed one within a budget, stop all by pid.

Each background process runs in its own session with its log in
<log_dir>/<name>.log (a foreground process owns the terminal); a process that
dies is restarted a bounded number of times within a window; stop_all() stops
every child by pid, SIGTERM first, SIGKILL after a grace period. Children
also get SIGTERM from the kernel if the supervisor itself is killed
(PR_SET_PDEATHSIG), so nothing is left behind. Nothing here knows the
stack: deploy/wiring.py says what to start, deploy/run_all.py runs it.

Standard library only, so that `run_all.sh --help` works before .venv exists.
"""

from __future__ import annotations

import ctypes
import functools
import os
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

ROOT = Path(__file__).resolve().parents[1]
STOP_GRACE_S = 5.0
POLL_S = 0.2
RESTART_DELAY_S = 1.0
USAGE_ERROR = 2  # exit code of common.cli.fail and argparse: restarting cannot help
_PR_SET_PDEATHSIG = 1


class RestartBudget:
    """At most `max_restarts` restarts within any `window_s` seconds (clock injected by the caller)."""

    def __init__(self, max_restarts: int, window_s: float):
        self.max_restarts = max_restarts
        self.window_s = window_s
        self._times: deque[float] = deque()

    def allow(self, now: float) -> bool:
        """Record a restart at `now` if the budget allows it; False means give up."""
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()
        if len(self._times) >= self.max_restarts:
            return False
        self._times.append(now)
        return True


@dataclass
class Spec:
    """How to start one supervised process."""

    name: str
    argv: list[str]
    foreground: bool = False  # teleop: owns the terminal (all of stdin/stdout/stderr) and writes its own log
    stop_grace_s: float = STOP_GRACE_S  # SIGKILL after this long without exiting
    retry_usage_errors: bool = False  # the router: a port still held for a moment is worth another try


@dataclass
class Child:
    spec: Spec
    budget: RestartBudget
    popen: subprocess.Popen[bytes] | None = None
    restart_at: float | None = None
    given_up: bool = False
    finished: bool = False  # the foreground process quit on its own (exit code 0)
    starts: int = 0


def _set_pdeathsig(supervisor_pid: int) -> None:
    """In the child: get SIGTERM if the supervisor dies, so that no orphan survives it.

    Between fork and exec the child still has the supervisor's Python signal handlers, which only
    note a signal: a SIGTERM from the supervisor's death in that window was swallowed, and a viewer
    and a recorder started then outlived a SIGKILLed run_all. So the default action comes back
    first; and a supervisor already gone before the prctl is caught by checking the parent after it.
    """
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass
    if os.getppid() != supervisor_pid:
        os.kill(os.getpid(), signal.SIGTERM)


def port_in_use(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.3)
        return s.connect_ex(("127.0.0.1", port)) == 0


class Supervisor:
    """Owns every child process: start, restart on crash within budget, stop all by pid."""

    def __init__(self, log_dir: Path, max_restarts: int, restart_window: float, out: TextIO = sys.stdout):
        self.log_dir = log_dir
        self.max_restarts = max_restarts
        self.restart_window = restart_window
        self.out = out
        self.children: list[Child] = []
        self.stopping = False
        self.quiet = False  # while the cockpit owns the screen, events go to run_all.log only
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log = open(log_dir / "run_all.log", "a", buffering=1)

    def say(self, message: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} run_all: {message}"
        if not self.quiet:
            print(line, file=self.out, flush=True)
        self._log.write(line + "\n")

    def add(self, spec: Spec) -> Child:
        child = Child(spec, RestartBudget(self.max_restarts, self.restart_window))
        self.children.append(child)
        self._start(child)
        return child

    def _start(self, child: Child) -> None:
        spec = child.spec
        log_path = self.log_dir / f"{spec.name}.log"
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        if spec.foreground:
            popen = subprocess.Popen(
                spec.argv, cwd=ROOT, env=env, preexec_fn=functools.partial(_set_pdeathsig, os.getpid())
            )
        else:
            log = open(log_path, "ab")
            log.write(
                f"===== {time.strftime('%Y-%m-%d %H:%M:%S')} start #{child.starts + 1}: {' '.join(spec.argv)}\n".encode()
            )
            log.flush()
            popen = subprocess.Popen(
                spec.argv,
                cwd=ROOT,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
                preexec_fn=functools.partial(_set_pdeathsig, os.getpid()),
            )
            log.close()
        child.popen = popen
        child.starts += 1
        child.restart_at = None
        where = "in the foreground" if spec.foreground else f"log {log_path}"
        self.say(f"started {spec.name} (pid {popen.pid}), {where}")

    def poll(self, now: float) -> None:
        """Notice exits and (re)start what is due; call every POLL_S seconds."""
        for child in self.children:
            if self.stopping or child.given_up or child.finished:
                continue
            if child.restart_at is not None:
                if now >= child.restart_at:
                    self._start(child)
                continue
            assert child.popen is not None
            code = child.popen.poll()
            if code is None:
                continue
            name = child.spec.name
            if child.spec.foreground and code == 0:
                child.finished = True
            elif code == USAGE_ERROR and not child.spec.retry_usage_errors:
                child.given_up = True
                self.say(
                    f"{name} refused to start (bad flags or config, not restarted): {self.last_line(name)}"
                )
            elif child.budget.allow(now):
                self.say(
                    f"{name} (pid {child.popen.pid}) exited with code {code}; restarting "
                    f"(see {self.log_dir / (name + '.log')})"
                )
                child.restart_at = now + RESTART_DELAY_S
            else:
                child.given_up = True
                self.say(
                    f"{name} exited with code {code}; giving up after {self.max_restarts} restarts "
                    f"within {self.restart_window:g} s (see {self.log_dir / (name + '.log')})"
                )

    def last_line(self, name: str) -> str:
        """The last line of a service's log: the one-line error of a service that refused to start."""
        try:
            lines = (self.log_dir / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return "(no log)"
        return lines[-1] if lines else "(empty log)"

    def child(self, name: str) -> Child | None:
        return next((c for c in self.children if c.spec.name == name), None)

    def stop_all(self) -> None:
        """Stop every child, one after the other in reverse start order (teleop first, router last).

        One at a time, so that the driver can still land its drones while the
        simulator (started before it) keeps answering.
        """
        self.stopping = True
        for child in sorted(reversed(self.children), key=lambda c: not c.spec.foreground):
            popen = child.popen
            if popen is None or popen.poll() is not None:
                continue
            _signal(popen, signal.SIGTERM)
            try:
                popen.wait(child.spec.stop_grace_s)
            except subprocess.TimeoutExpired:
                self.say(
                    f"{child.spec.name} (pid {popen.pid}) ignored SIGTERM for {child.spec.stop_grace_s:g} s: SIGKILL"
                )
                _signal(popen, signal.SIGKILL)
                popen.wait(5)
        self.say("all processes stopped")
        self._log.close()


def _signal(popen: subprocess.Popen[bytes], sig: int) -> None:
    try:
        popen.send_signal(sig)
    except ProcessLookupError:
        pass
