"""The stack's wiring: which services make up tello-twin and the command line each one is started with.

One table for the supervisor behind run_all.sh and for the tests' Stack
(tests/support/stack.py), so that a test starts a service exactly the way a
user's stack does. Standard library only (the supervisor imports it before
.venv exists).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SERVICES = ("sim", "driver", "twin", "rrn", "mission", "viz", "recorder")  # start order; teleop comes last
DEFAULT_SIM_IP = "127.0.1.1"
DEFAULT_LOCAL_IP = "127.0.2.1"
DEFAULT_VIZ_PORT = 8765  # the Foxglove app's default


@dataclass(frozen=True)
class Layout:
    """Where the stack's pieces meet: the drones, their addresses, the ports and the directories."""

    ids: Sequence[str]
    sim_ip: str = DEFAULT_SIM_IP
    local_ip: str = DEFAULT_LOCAL_IP
    real: bool = False
    interfaces: Sequence[str] = field(default_factory=tuple)  # real: one Wi-Fi adapter per drone
    drone_ips: Sequence[str] = field(default_factory=tuple)  # station mode: one address per drone
    viz_port: int = DEFAULT_VIZ_PORT
    record_dir: Path = ROOT / "flights"
    log_dir: Path = ROOT / "logs"
    config: str | None = None  # the stack TOML every service reads its own section of


def drone_flags(ids: Sequence[str]) -> list[str]:
    """`--drones N` for ids 1..N (what run_all.sh passes), `--id ...` for any other set."""
    if list(ids) == [str(n) for n in range(1, len(ids) + 1)]:
        return ["--drones", str(len(ids))]
    return ["--id", *ids]


def _driver_addresses(layout: Layout) -> list[str]:
    """Station mode names every drone; the simulator's scheme needs its base; a real Tello its default."""
    if layout.drone_ips:
        return ["--drone-ip", *layout.drone_ips]
    return [] if layout.real else ["--drone-ip", layout.sim_ip]


def service_argv(name: str, layout: Layout, zenoh: str) -> list[str]:
    """`python -m services.<name> ...`: the full command line of one service of the stack."""
    per_service: dict[str, list[str]] = {
        "sim": drone_flags(layout.ids)
        + (["--drone-ip", *layout.drone_ips] if layout.drone_ips else ["--ip", layout.sim_ip]),
        "driver": drone_flags(layout.ids)
        + (["--real"] if layout.real else ["--local-ip", layout.local_ip])
        + _driver_addresses(layout)
        + (["--interface", *layout.interfaces] if layout.interfaces else []),
        "twin": drone_flags(layout.ids),
        "rrn": drone_flags(layout.ids),
        "mission": drone_flags(layout.ids),
        "viz": [*drone_flags(layout.ids), "--viz-port", str(layout.viz_port)],
        "recorder": ["--dir", str(layout.record_dir)],  # records every key of every drone
        "teleop": ["--id", *layout.ids, "--log-dir", str(layout.log_dir)],
    }
    if name not in per_service:
        raise ValueError(f"unknown service {name!r} (choose from {', '.join(per_service)})")
    config = ["--config", layout.config] if layout.config else []
    return [sys.executable, "-m", f"services.{name}", *per_service[name], "--zenoh", zenoh, *config]
