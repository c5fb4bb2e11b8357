"""tello-driver: the one process that speaks UDP to the drone(s), with pacing and fail-safe landing."""

from __future__ import annotations

import argparse

from common.cli import base_parser, drone_ids, fail, run_main, setup_logging, stop_event
from common.config import load_section
from common.session import make_config
from services.driver.config import DriverConfig
from services.driver.guard import Guard
from services.driver.ifwatch import WatchError
from services.driver.link import LinkError
from services.driver.node import Driver


def parser() -> argparse.ArgumentParser:
    p = base_parser("tello-driver", __doc__.splitlines()[0])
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
        "--pacing", type=float, metavar="S", help="at most one datagram per S seconds [pacing_s, 0.1]"
    )
    s.add_argument(
        "--tries", type=int, metavar="N", help="sends of an answered command before link lost [tries, 3]"
    )
    s.add_argument(
        "--queue-max", type=int, metavar="N", help="queued commands before rejecting [queue_max, 32]"
    )
    s.add_argument(
        "--grace",
        type=float,
        metavar="S",
        help="hover this long before landing when control is lost [grace_s, 5]",
    )
    s.add_argument(
        "--idle-limit",
        type=float,
        metavar="S",
        help="no controller and no command this long: hover, then land [idle_limit_s, 60]",
    )
    s.add_argument(
        "--keepalive", type=float, metavar="S", help="keep the drone's 15 s watchdog away [keepalive_s, 5]"
    )
    s.add_argument(
        "--battery-warn", type=int, metavar="PCT", help="warn below this battery %% [battery_warn, 10]"
    )
    s.add_argument(
        "--battery-critical", type=int, metavar="PCT", help="land below this battery %% [battery_critical, 5]"
    )
    s.add_argument(
        "--land-wait", type=float, metavar="S", help="on stop, wait this long for landing [land_wait_s, 10]"
    )
    s.add_argument(
        "--map",
        metavar="FILE",
        help="GeoJSON map of the flying area (docs/map.md): the guard checks every command against it [map]",
    )
    return p


def main(argv: list[str] | None = None) -> None:
    run_main(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = parser().parse_args(argv)
    setup_logging(args.log_level)
    ids = drone_ids(args)
    overrides: dict[str, object] = {
        "drone_ip": args.drone_ip,
        "drone_port": args.drone_port,
        "local_ip": args.local_ip,
        "state_port": args.state_port,
        "interface": args.interface,
        "real": args.real,
        "allow_network_change": args.allow_network_change,
        "pacing_s": args.pacing,
        "tries": args.tries,
        "queue_max": args.queue_max,
        "grace_s": args.grace,
        "idle_limit_s": args.idle_limit,
        "keepalive_s": args.keepalive,
        "battery_warn": args.battery_warn,
        "battery_critical": args.battery_critical,
        "land_wait_s": args.land_wait,
        "map": args.map,
    }
    cfg = load_section(DriverConfig, args.config, "driver", overrides)
    zconf = make_config(args.zenoh)
    stop = stop_event()
    guard = None
    if cfg.map is not None:
        from common.worldmap import MapError, load_map  # shapely: paid only with a map

        try:
            guard = Guard(load_map(cfg.map), cfg.guard.params())
        except MapError as exc:
            fail(f"{exc} (fix the map or leave out --map)")
    try:
        driver = Driver(cfg, ids, zconf, guard)
    except (LinkError, WatchError) as exc:
        fail(str(exc))
    driver.run(stop)
    return 0


if __name__ == "__main__":
    main()
