"""The command line every service shares: ids, --zenoh, --config, logging, one-line errors."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Callable
from typing import NoReturn

from common import keys
from common.config import ConfigError
from common.session import DEFAULT_ENDPOINT, SessionConfigError

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def base_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """A parser with the flags every service takes: --id/--drones, --zenoh, --config, --log-level."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    ids = parser.add_mutually_exclusive_group()
    ids.add_argument("--id", nargs="+", metavar="ID", dest="ids", help="drone id(s) to serve (default: 1)")
    ids.add_argument("--drones", type=int, metavar="N", help="serve drones 1..N (simulated fleet)")
    parser.add_argument(
        "--zenoh",
        metavar="CONFIG",
        help=f"Zenoh JSON5 config file, or a router endpoint (default: client of {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--config", metavar="FILE", help="TOML or JSON config file (this service reads its own section)"
    )
    parser.add_argument(
        "--log-level",
        default="INFO",
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="log level (default: INFO)",
    )
    return parser


def drone_ids(args: argparse.Namespace) -> list[str]:
    """The ids from --id or --drones, validated; exits with a one-line message on a bad id."""
    if getattr(args, "drones", None) is not None:
        if args.drones < 1:
            fail("--drones must be at least 1")
        return [str(n) for n in range(1, args.drones + 1)]
    ids = args.ids or ["1"]
    try:
        for i in ids:
            if i == keys.ANY:
                raise keys.InvalidDroneId("'*' is not a drone id here; list the ids")
            keys.validate_id(i)
    except keys.InvalidDroneId as exc:
        fail(str(exc))
    if len(set(ids)) != len(ids):
        fail("--id: each id may appear once")
    return list(ids)


def setup_logging(level: str = "INFO") -> None:
    logging.basicConfig(level=getattr(logging, level), format=LOG_FORMAT, stream=sys.stderr)


def fail(message: str, code: int = 2) -> NoReturn:
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(code)


def stop_event() -> threading.Event:
    """An event set by SIGINT or SIGTERM: services run until it is set, then clean up."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def run_main(fn: Callable[[], int | None]) -> NoReturn:
    """Run a service's main; errors a user can cause end in one line, not a traceback."""
    try:
        code = fn()
    except (ConfigError, SessionConfigError, keys.InvalidDroneId) as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        code = 130
    raise SystemExit(code or 0)
