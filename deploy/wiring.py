"""The stack's wiring: which services make up tello-twin and the command line each one is started with.

One table for the supervisor behind run_all.sh and for the tests' Stack
(tests/support/stack.py), so that a test starts a service exactly the way a
user's stack does. Standard library only (the supervisor imports it before
.venv exists).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Start order; teleop comes last. They stop in the reverse order, so the recorder, first, keeps the
# driver's landings at shutdown.
SERVICES = ("recorder", "sim", "driver", "twin", "rrn", "mission", "viz")
# The per-frame services: with `procs` > 1 each runs as that many processes, each serving one slice
# of the ids, so that a large fleet uses every core (one Python process runs on one at a time).
SLICED = ("sim", "driver", "twin")
DEFAULT_SIM_IP = "127.0.1.1"
DEFAULT_LOCAL_IP = "127.0.2.1"
DEFAULT_VIZ_PORT = 8765  # the Foxglove app's default
MAP_READERS = frozenset({"sim", "driver", "twin", "viz"})  # the services that take --map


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
    record_dir: Path = ROOT / "flights"  # the recorder's MCAP files
    routes_dir: Path = ROOT / "routes"  # rrn's recorded routes
    trajectory_dir: Path = ROOT / "recordings"  # the twin's trajectory and command-log CSVs
    log_dir: Path = ROOT / "logs"
    config: str | None = None  # the stack TOML every service reads its own section of
    map: str | None = None  # the GeoJSON map (docs/map.md) of every service that reads one
    procs: int = 1  # processes of each SLICED service, each serving a contiguous slice of the ids

    def sliced(self, k: int) -> Layout:
        """The layout of the k-th of `procs` processes (0-based): its ids, and their addresses or
        interfaces where those are listed per drone."""
        lo, hi = slice_bounds(len(self.ids), self.procs, k)
        return replace(
            self,
            ids=list(self.ids[lo:hi]),
            drone_ips=list(self.drone_ips[lo:hi]),
            interfaces=list(self.interfaces[lo:hi]),
            procs=1,
        )


def slice_bounds(n: int, procs: int, k: int) -> tuple[int, int]:
    """Indices [lo, hi) of the k-th of `procs` near-equal contiguous slices of n items."""
    return n * k // procs, n * (k + 1) // procs


def drone_flags(ids: Sequence[str]) -> list[str]:
    """`--drones N` for ids 1..N (what run_all.sh passes), `--ids A-B` for another run of numbers
    (one process's slice), `--id ...` for any other set."""
    if list(ids) == [str(n) for n in range(1, len(ids) + 1)]:
        return ["--drones", str(len(ids))]
    if len(ids) > 1 and all(i.isdigit() and not i.startswith("0") for i in ids):
        first = int(ids[0])
        if list(ids) == [str(n) for n in range(first, first + len(ids))]:
            return ["--ids", f"{first}-{first + len(ids) - 1}"]
    return ["--id", *ids]


def _driver_addresses(layout: Layout) -> list[str]:
    """Station mode names every drone; the simulator's scheme needs its base; a real Tello its default."""
    if layout.drone_ips:
        return ["--drone-ip", *layout.drone_ips]
    return [] if layout.real else ["--drone-ip", layout.sim_ip]


def processes(name: str, layout: Layout, zenoh: str) -> list[tuple[str, list[str]]]:
    """(process name, command line) of each process of one service: `name` itself, or for a SLICED
    service with `procs` > 1 `name.1` .. `name.N`, each serving its slice of the ids."""
    if name not in SLICED or layout.procs <= 1:
        return [(name, service_argv(name, layout, zenoh))]
    return [
        (f"{name}.{k + 1}", service_argv(name, layout.sliced(k), zenoh))
        for k in range(layout.procs)
        if layout.sliced(k).ids
    ]


def service_argv(name: str, layout: Layout, zenoh: str) -> list[str]:
    """`python -m services.<name> ...`: the full command line of one service of the stack."""
    per_service: dict[str, list[str]] = {
        "sim": drone_flags(layout.ids)
        + (["--drone-ip", *layout.drone_ips] if layout.drone_ips else ["--ip", layout.sim_ip]),
        "driver": drone_flags(layout.ids)
        + (["--real"] if layout.real else ["--local-ip", layout.local_ip])
        + _driver_addresses(layout)
        + (["--interface", *layout.interfaces] if layout.interfaces else []),
        "twin": [*drone_flags(layout.ids), "--record-dir", str(layout.trajectory_dir)],
        "rrn": [*drone_flags(layout.ids), "--routes-dir", str(layout.routes_dir)],
        "mission": drone_flags(layout.ids),
        "viz": [*drone_flags(layout.ids), "--viz-port", str(layout.viz_port)],
        "recorder": ["--dir", str(layout.record_dir)],  # records every key of every drone
        "teleop": ["--id", *layout.ids, "--log-dir", str(layout.log_dir)],
    }
    if name not in per_service:
        raise ValueError(f"unknown service {name!r} (choose from {', '.join(per_service)})")
    config = ["--config", layout.config] if layout.config else []
    worldmap = ["--map", layout.map] if layout.map and name in MAP_READERS else []
    return [
        sys.executable,
        "-m",
        f"services.{name}",
        *per_service[name],
        "--zenoh",
        zenoh,
        *config,
        *worldmap,
    ]
