"""Build a cockpit wired to a real router, for Textual's headless Pilot."""

from __future__ import annotations

import asyncio
import csv
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Awaitable, Callable

from services.teleop.app import CockpitApp
from services.teleop.cmdlog import CommandLog
from services.teleop.config import TeleopConfig
from services.teleop.keymap import build_keymap
from services.teleop.model import Fleet
from services.teleop.node import TeleopNode

SIZE = (120, 36)


@dataclass
class Cockpit:
    app: CockpitApp
    node: TeleopNode
    fleet: Fleet
    cmdlog: CommandLog

    def log_rows(self) -> list[dict[str, str]]:
        with open(self.cmdlog.path, newline="") as f:
            return list(csv.DictReader(f))


def make_cockpit(endpoint: str, ids: list[str], log_dir: Path, **cfg: object) -> Cockpit:
    config = TeleopConfig.model_validate(cfg)
    fleet = Fleet(ids)
    cmdlog = CommandLog(log_dir)
    node = TeleopNode(ids, endpoint, fleet, cmdlog, poll_s=config.status_poll_s)
    app = CockpitApp(ids, config, build_keymap(config.keys), node, fleet)
    return Cockpit(app, node, fleet, cmdlog)


def run_cockpit(cockpit: Cockpit, body: Callable[..., Awaitable[None]], connect: bool = True) -> None:
    """Start the node, run the app headless, call `await body(pilot)`, then close everything."""

    async def main() -> None:
        async with cockpit.app.run_test(size=SIZE) as pilot:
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
