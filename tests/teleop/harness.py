"""Build a cockpit wired to a real router, for Textual's headless Pilot."""

from __future__ import annotations

import asyncio
import csv
import fcntl
import os
import re
import struct
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

from common.models import FlightState, Pose, StateFrame
from services.teleop.app import CockpitApp
from services.teleop.cmdlog import CommandLog
from services.teleop.config import TeleopConfig
from services.teleop.keymap import build_keymap
from services.teleop.model import Fleet
from services.teleop.node import TeleopNode
from tests.support import ROOT, Proc, Processes, messages

SIZE = (120, 36)
ANSI = re.compile(r"\x1b\[[0-9;?<>=]*[ -/]*[@-~]|\x1b[@-_]")


@dataclass
class Cockpit:
    app: CockpitApp
    node: TeleopNode
    fleet: Fleet
    cmdlog: CommandLog

    def log_rows(self) -> list[dict[str, str]]:
        with open(self.cmdlog.path, newline="") as f:
            return list(csv.DictReader(f))


def state_frame(
    drone_id: str, bat: int = 80, templ: int = 60, temph: int = 62, h: int = 80, tof: int = 90
) -> StateFrame:
    """A hovering drone's frame, received now, 12 s into its flight."""
    now = time.time() - messages.T0
    return messages.state_frame(
        now, 1, h=h, tof=tof, baro=180.0, bat=bat, drone_id=drone_id, templ=templ, temph=temph, motor_s=12
    )


def pose(
    drone_id: str,
    x: float = 0.0,
    y: float = 0.0,
    state: FlightState = FlightState.HOVERING,
    battery: int = 80,
) -> Pose:
    return messages.pose(drone_id, x=x, y=y, state=state, battery=battery)


def make_cockpit(endpoint: str, ids: list[str], log_dir: Path, **cfg: object) -> Cockpit:
    config = TeleopConfig.model_validate(cfg)
    fleet = Fleet(ids)
    cmdlog = CommandLog(log_dir)
    node = TeleopNode(ids, config, endpoint, fleet, cmdlog)
    app = CockpitApp(ids, config, build_keymap(config.keys), node, fleet)
    return Cockpit(app, node, fleet, cmdlog)


def run_cockpit(
    cockpit: Cockpit,
    body: Callable[..., Awaitable[None]],
    connect: bool = True,
    size: tuple[int, int] = SIZE,
) -> None:
    """Start the node, run the app headless at `size`, call `await body(pilot)`, then close everything."""

    async def main() -> None:
        async with cockpit.app.run_test(size=size) as pilot:
            if connect:
                await until(pilot, lambda: cockpit.node.connected, 10.0, "session open")
            await body(pilot)

    cockpit.node.start()
    try:
        asyncio.run(main())
    finally:
        cockpit.node.close()
        cockpit.cmdlog.close()


async def until(pilot, predicate: Callable[[], object], timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await pilot.pause(0.05)


def text_of(app: CockpitApp, selector: str) -> str:
    """The plain text a Static shows (markup stripped)."""
    return str(app.query_one(selector).render())


class PtyTeleop:
    """`python -m services.teleop` on a pseudo-terminal, as a person runs it; keys are typed into the pty.

    The process is registered with the `procs` fixture, so it is stopped at teardown even on failure.
    """

    def __init__(self, procs: Processes, *args: str, cols: int = 120, rows: int = 36):
        master, slave = os.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        self.log_path = procs.log_dir / f"teleop-pty-{len(procs.procs)}.log"
        env = {**os.environ, "TERM": "xterm-256color", "PYTHONUNBUFFERED": "1"}
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "services.teleop", *args],
            cwd=ROOT,
            stdin=slave,
            stdout=slave,
            stderr=slave,
            env=env,
            start_new_session=True,
        )
        os.close(slave)
        self._master = master
        self._screen = bytearray()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        procs.procs.append(Proc("teleop-pty", self.popen, self.log_path))

    def _drain(self) -> None:
        with open(self.log_path, "wb") as log:
            while True:
                try:
                    data = os.read(self._master, 65536)
                except OSError:
                    return
                if not data:
                    return
                log.write(data)
                with self._lock:
                    self._screen += data

    def type(self, keys: str | bytes) -> None:
        os.write(self._master, keys.encode() if isinstance(keys, str) else keys)

    def output(self) -> str:
        """Everything written to the terminal so far, escape sequences removed."""
        with self._lock:
            raw = self._screen.decode(errors="replace")
        return ANSI.sub("", raw)
