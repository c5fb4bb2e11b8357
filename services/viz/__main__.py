"""tello-viz: the fleet, live in the Foxglove app, over the Foxglove WebSocket protocol."""

from __future__ import annotations

import argparse

from common.mapfile import load_optional_map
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
    parser.add_argument("--map", metavar="FILE", help="GeoJSON map of the flying area (docs/map.md)")


SPEC = ServiceSpec("tello-viz", __doc__, "viz", VizConfig, add_flags=_flags)


def serve(ctx: ServiceContext[VizConfig]) -> None:
    worldmap = load_optional_map(ctx.config.map)
    VizNode(ctx.ids, ctx.config, ctx.zenoh_arg, worldmap).run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
