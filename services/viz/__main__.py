"""tello-viz: the fleet, live in the Foxglove app, over the Foxglove WebSocket protocol."""

from __future__ import annotations

import argparse

from common.service import ServiceContext, ServiceSpec, service_main
from services.viz.config import DEFAULT_PORT, VizConfig
from services.viz.node import VizNode


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--viz-port",
        dest="port",
        type=int,
        metavar="PORT",
        help=f"WebSocket port on 127.0.0.1 (default {DEFAULT_PORT})",
    )


SPEC = ServiceSpec("tello-viz", __doc__, "viz", VizConfig, add_flags=_flags)


def serve(ctx: ServiceContext[VizConfig]) -> None:
    VizNode(ctx.ids, ctx.config, ctx.zenoh_arg).run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
