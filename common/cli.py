"""The command line every service shares: ids, --zenoh, --config, logging, one-line errors."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import traceback
from collections import Counter
from collections.abc import Callable
from typing import NoReturn

from common import keys
from common.config import ConfigError
from common.session import DEFAULT_ENDPOINT, SessionConfigError

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def base_parser(prog: str, description: str, ids_default: str = "1") -> argparse.ArgumentParser:
    """A parser with the flags every service takes: --id/--ids/--drones, --zenoh, --config, --log-level."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    ids = parser.add_mutually_exclusive_group()
    ids.add_argument(
        "--id", nargs="+", metavar="ID", dest="ids", help=f"drone id(s) to serve (default: {ids_default})"
    )
    ids.add_argument(
        "--ids",
        metavar="RANGES",
        dest="id_ranges",
        help="numeric ids as ranges and lists, e.g. 1-500 or 1-3,7,10-12 (one slice of a large fleet)",
    )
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


MAX_RANGE_IDS = 100_000  # a typo such as 1-5000000 is an error, not a process that binds millions of sockets


def parse_id_ranges(text: str) -> list[str]:
    """ "1-3,7,10-12" -> ["1", "2", "3", "7", "10", "11", "12"]; ValueError saying what is wrong.

    Numbers only (the fleet's ids are numbers 1..N); each id once, in the order given.
    """
    ids: list[str] = []
    for part in text.split(","):
        part = part.strip()
        low, dash, high = part.partition("-")
        if not part or not low.isdigit() or (dash and not high.isdigit()):
            raise ValueError(f"--ids {text!r}: {part!r} is not a number N or a range N-M of numbers from 1")
        first, last = int(low), int(high) if dash else int(low)
        if first < 1:
            raise ValueError(f"--ids {text!r}: {part!r}: ids start at 1")
        if first > last:
            raise ValueError(f"--ids {text!r}: range {part!r} runs backwards ({first} > {last})")
        if len(ids) + last - first + 1 > MAX_RANGE_IDS:
            raise ValueError(f"--ids {text!r}: more than {MAX_RANGE_IDS} ids")
        ids.extend(str(n) for n in range(first, last + 1))
    twice = sorted((i for i, k in Counter(ids).items() if k > 1), key=int)
    if twice:
        raise ValueError(f"--ids {text!r}: {', '.join(twice[:5])} given twice: each id may appear once")
    return ids


def ids_given(args: argparse.Namespace) -> bool:
    """Whether --id, --ids or --drones is on the command line."""
    return any(getattr(args, name, None) is not None for name in ("ids", "id_ranges", "drones"))


def drone_ids(args: argparse.Namespace) -> list[str]:
    """The ids from --id, --ids or --drones, validated; exits with a one-line message on a bad id."""
    if getattr(args, "drones", None) is not None:
        if args.drones < 1:
            fail("--drones must be at least 1")
        return [str(n) for n in range(1, args.drones + 1)]
    if getattr(args, "id_ranges", None) is not None:
        try:
            return parse_id_ranges(args.id_ranges)
        except ValueError as exc:
            fail(str(exc))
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
    print_error(message)
    raise SystemExit(code)


def print_error(message: str) -> None:
    """The one line a user's error ends a process with."""
    print(f"error: {message}", file=sys.stderr)


def stop_event() -> threading.Event:
    """An event set by SIGINT, SIGTERM or SIGHUP (the terminal or ssh session went): services run until it
    is set, then clean up (the driver lands its drones first)."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)
    return stop


def run_main(fn: Callable[[], int | None]) -> NoReturn:
    """Run a process's main and end the process; errors a user can cause end in one line, not a traceback.

    The process ends with os._exit once `fn` is done and its sessions are closed,
    skipping the interpreter's finalization: zenoh's runtime threads may still drop
    Python callbacks then, and a thread taking the GIL during finalization aborts
    the process ("FATAL: exception not rethrown", SIGABRT). CI saw it once in the
    sim and once in teleop, about one run in twenty under load.
    """
    try:
        code = _exit_code(fn)
    except BaseException:  # printed as the interpreter would, then the same fast exit
        traceback.print_exc()
        code = 1
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _exit_code(fn: Callable[[], int | None]) -> int:
    try:
        return fn() or 0
    except (ConfigError, SessionConfigError, keys.InvalidDroneId) as exc:
        print_error(str(exc))
        return 2
    except KeyboardInterrupt:
        return 130
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        print(exc.code, file=sys.stderr)
        return 1
