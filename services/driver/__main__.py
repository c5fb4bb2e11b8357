"""tello-driver: the one process that speaks UDP to the drone(s), with pacing and fail-safe landing."""

from __future__ import annotations

import argparse

from common.cli import fail
from common.mapfile import load_optional_map
from common.service import ServiceContext, ServiceSpec, service_main
from services.driver.config import DriverConfig
from services.driver.guard import Guard
from services.driver.ifwatch import WatchError
from services.driver.link import LinkError
from services.driver.node import DriverNode


def _flags(p: argparse.ArgumentParser) -> None:
    """The driver's own flags; each `dest` is a field of DriverConfig, so the flag overrides that key."""
    a = p.add_argument_group("drone addresses")
    a.add_argument(
        "--drone-ip",
        nargs="+",
        metavar="IP",
        help="one: drone n at IP+n-1 (default 127.0.1.1; with --real: the drone); one per drone: station mode",
    )
    a.add_argument("--drone-port", type=int, metavar="PORT", help="drone command port (default 8889)")
    a.add_argument(
        "--local-ip",
        nargs="+",
        metavar="IP",
        help="local base address (default 127.0.2.1), or one address per drone",
    )
    a.add_argument("--state-port", type=int, metavar="PORT", help="local state port (default 8890)")
    a.add_argument(
        "--interface",
        nargs="+",
        metavar="NAME",
        help="one network interface per id (e.g. wlan1 wlan2): every drone at one address (with --real"
        " 192.168.10.1), each drone's sockets bound to its interface; needs root or CAP_NET_RAW",
    )
    a.add_argument(
        "--real",
        action="store_true",
        default=None,
        help="a real Tello (default 192.168.10.1); one drone without --local-ip binds the wildcard",
    )
    s = p.add_argument_group("safety (config keys of [driver] in brackets)")
    s.add_argument(
        "--allow-network-change",
        action="store_true",
        default=None,
        help="forward wifi and ap, which change how the drone is reached [allow_network_change, off]",
    )
    s.add_argument(
        "--pacing",
        dest="pacing_s",
        type=float,
        metavar="S",
        help="at most one datagram per S seconds [pacing_s, 0.1]",
    )
    s.add_argument(
        "--tries",
        type=int,
        metavar="N",
        help="sends of a command harmless to repeat, or of the probe after a late move, before the link"
        " counts as lost [tries, 3]",
    )
    s.add_argument(
        "--queue-max", type=int, metavar="N", help="queued commands before rejecting [queue_max, 32]"
    )
    s.add_argument(
        "--grace",
        dest="grace_s",
        type=float,
        metavar="S",
        help="hover this long before landing when control is lost [grace_s, 5]",
    )
    s.add_argument(
        "--idle-limit",
        dest="idle_limit_s",
        type=float,
        metavar="S",
        help="no controller and no command this long: hover, then land [idle_limit_s, 60]",
    )
    s.add_argument(
        "--keepalive",
        dest="keepalive_s",
        type=float,
        metavar="S",
        help="keep the drone's 15 s watchdog away [keepalive_s, 5]",
    )
    s.add_argument(
        "--battery-warn", type=int, metavar="PCT", help="warn below this battery %% [battery_warn, 10]"
    )
    s.add_argument(
        "--battery-critical", type=int, metavar="PCT", help="land below this battery %% [battery_critical, 5]"
    )
    s.add_argument(
        "--land-wait",
        dest="land_wait_s",
        type=float,
        metavar="S",
        help="on stop, wait this long for landing [land_wait_s, 10]",
    )
    s.add_argument(
        "--map",
        metavar="FILE",
        help="GeoJSON map of the flying area (docs/map.md): the guard checks every command against it [map]",
    )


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
