"""tello-rrn: record routes flown on tello/<id>/cmd and fly them again, open or closed loop."""

from __future__ import annotations

import argparse

from common.service import ServiceContext, ServiceSpec, service_main
from services.rrn.config import RrnConfig
from services.rrn.node import RrnNode


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--routes-dir",
        dest="routes_dir",
        metavar="DIR",
        help="where route files go (default: [rrn] routes_dir, ./routes)",
    )


SPEC = ServiceSpec("tello-rrn", __doc__, "rrn", RrnConfig, add_flags=_flags)


def serve(ctx: ServiceContext[RrnConfig]) -> None:
    RrnNode(ctx.ids, ctx.config, ctx.zenoh_arg).run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
