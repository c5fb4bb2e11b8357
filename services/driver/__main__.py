"""tello-driver: the one process that speaks UDP to the drone(s), with pacing and fail-safe landing."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from common.cli import fail
from common.mapfile import load_optional_map
from common.service import ServiceContext, ServiceSpec, service_main
from services.driver.config import DriverConfig
from services.driver.guard import Guard
from services.driver.ifwatch import WatchError
from services.driver.link import LinkError
from services.driver.node import DriverNode


@dataclass(frozen=True)
class _Flag:
    """One of the driver's flags; its `dest` (from the flag's name unless given) is a DriverConfig field."""

    name: str
    help: str
    metavar: str | None = None
    type: Callable[[str], object] | None = None
    dest: str | None = None
    many: bool = False  # one value for all drones or one per drone (nargs "+")

    def add(self, group: argparse._ArgumentGroup) -> None:
        dest = self.dest or self.name.removeprefix("--").replace("-", "_")
        if self.metavar is None:  # a switch; None (not False) when absent, so the config file's value stands
            group.add_argument(self.name, action="store_true", default=None, dest=dest, help=self.help)
            return
        shape: dict[str, Any] = {"nargs": "+"} if self.many else {"type": self.type}
        group.add_argument(self.name, metavar=self.metavar, dest=dest, help=self.help, **shape)


_ADDRESSES = (
    _Flag(
        "--drone-ip",
        "one: drone n at IP+n-1 (default 127.0.1.1; with --real: the drone); one per drone: station mode",
        "IP",
        many=True,
    ),
    _Flag("--drone-port", "drone command port (default 8889)", "PORT", int),
    _Flag("--local-ip", "local base address (default 127.0.2.1), or one address per drone", "IP", many=True),
    _Flag("--state-port", "local state port (default 8890)", "PORT", int),
    _Flag(
        "--interface",
        "one network interface per id (e.g. wlan1 wlan2): every drone at one address (with --real"
        " 192.168.10.1), each drone's sockets bound to its interface; needs root or CAP_NET_RAW",
        "NAME",
        many=True,
    ),
    _Flag("--real", "a real Tello (default 192.168.10.1); one drone without --local-ip binds the wildcard"),
)
_SAFETY = (
    _Flag(
        "--allow-network-change",
        "forward wifi and ap, which change how the drone is reached [allow_network_change, off]",
    ),
    _Flag("--pacing", "at most one datagram per S seconds [pacing_s, 0.1]", "S", float, "pacing_s"),
    _Flag(
        "--tries",
        "sends of a command harmless to repeat, or of the probe after a late move, before the link"
        " counts as lost [tries, 3]",
        "N",
        int,
    ),
    _Flag("--queue-max", "queued commands before rejecting [queue_max, 32]", "N", int),
    _Flag(
        "--grace", "hover this long before landing when control is lost [grace_s, 5]", "S", float, "grace_s"
    ),
    _Flag(
        "--idle-limit",
        "no controller and no command this long: hover, then land [idle_limit_s, 60]",
        "S",
        float,
        "idle_limit_s",
    ),
    _Flag("--keepalive", "keep the drone's 15 s watchdog away [keepalive_s, 5]", "S", float, "keepalive_s"),
    _Flag("--battery-warn", "warn below this battery %% [battery_warn, 10]", "PCT", int),
    _Flag("--battery-critical", "land below this battery %% [battery_critical, 5]", "PCT", int),
    _Flag("--land-wait", "on stop, wait this long for landing [land_wait_s, 10]", "S", float, "land_wait_s"),
    _Flag(
        "--map",
        "GeoJSON map of the flying area (docs/map.md): the guard checks every command against it [map]",
        "FILE",
    ),
)


def _flags(p: argparse.ArgumentParser) -> None:
    """The driver's own flags; each `dest` is a field of DriverConfig, so the flag overrides that key."""
    addresses = p.add_argument_group("drone addresses")
    for flag in _ADDRESSES:
        flag.add(addresses)
    safety = p.add_argument_group("safety (config keys of [driver] in brackets)")
    for flag in _SAFETY:
        flag.add(safety)


SPEC = ServiceSpec("tello-driver", __doc__, "driver", DriverConfig, add_flags=_flags)


def serve(ctx: ServiceContext[DriverConfig]) -> None:
    worldmap = load_optional_map(ctx.config.map)
    guard = None if worldmap is None else Guard(worldmap, ctx.config.guard.params())
    try:
        driver = DriverNode(ctx.config, ctx.ids, ctx.zenoh_arg, guard)
    except (LinkError, WatchError) as exc:
        fail(str(exc))
    driver.run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
