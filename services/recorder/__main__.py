"""tello-record (every fleet key into rotating MCAP files) and tello-replay (a recording back onto Zenoh)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common import keys
from common.cli import fail, run_main, setup_logging, stop_event
from common.service import ServiceContext, ServiceSpec, service_main
from services.recorder.config import RecorderConfig
from services.recorder.node import RecorderNode, ReplayPlan, ReplayRefused, replay


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dir", metavar="DIR", help="where the MCAP files go (default: [recorder] dir, ./flights)"
    )


SPEC = ServiceSpec(
    "tello-record",
    "Record every key of the fleet (tello/**), or of the drones given, into rotating MCAP files; "
    "play one back with `replay FILE...` (tello-replay; `replay --help`).",
    "recorder",
    RecorderConfig,
    add_flags=_flags,
    every_drone=True,
)


def serve(ctx: ServiceContext[RecorderConfig]) -> None:
    RecorderNode(ctx.config, ctx.zenoh_arg, ctx.ids).run(ctx.stop)


def _rename(pairs: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for pair in pairs:
        old, sep, new = pair.partition("=")
        if not sep:
            fail(f"--as {pair!r}: expected OLD=NEW, e.g. 1=replay1")
        out[keys.validate_id(old)] = keys.validate_id(new)
    return out


def _replay(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="tello-replay",
        description="Play MCAP recordings back onto Zenoh, at their pace or faster. Refused onto a drone "
        "whose driver or sim is live (it would fly the recorded commands again): replay under another "
        "id with --as.",
    )
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE", help="MCAP recording(s), in order")
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="1: recorded pace (default); 4: four times faster; 0: at once",
    )
    parser.add_argument(
        "--only", metavar="KEYS", help="comma-separated key suffixes to replay, e.g. state,cmd,events"
    )
    parser.add_argument(
        "--as",
        dest="rename",
        action="append",
        default=[],
        metavar="OLD=NEW",
        help="replay drone OLD under id NEW (repeatable)",
    )
    parser.add_argument("--zenoh", metavar="CONFIG", help="Zenoh JSON5 config file, or a router endpoint")
    parser.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    args = parser.parse_args(argv)
    setup_logging(args.log_level)
    if args.speed < 0:
        fail("--speed must be 0 or more")
    for f in args.files:
        if not f.is_file():
            fail(f"{f}: no such recording")
    only = frozenset(s.strip() for s in args.only.split(",") if s.strip()) if args.only else frozenset()
    plan = ReplayPlan(files=list(args.files), speed=args.speed, only=only, rename=_rename(args.rename))
    try:
        replay(plan, args.zenoh, stop_event())
    except ReplayRefused as exc:
        fail(str(exc))
    return 0


def main(argv: list[str] | None = None) -> None:
    """tello-record; `tello-record replay ...` is tello-replay."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["replay"]:
        replay_main(argv[1:])
    service_main(SPEC, serve, argv)


def replay_main(argv: list[str] | None = None) -> None:
    run_main(lambda: _replay(argv))


if __name__ == "__main__":
    main()
