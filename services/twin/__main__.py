"""tello-twin: the digital twin of one or many Tellos (pose, flight state, recordings, pose queries)."""

from __future__ import annotations

import argparse
from pathlib import Path

from common.config import ConfigError, load_section
from common.mapfile import load_optional_map
from common.pads import PadLayout
from common.service import ServiceContext, ServiceSpec, service_main
from services.twin.config import TwinConfig
from services.twin.node import TwinNode


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--record-dir",
        dest="record_dir",
        metavar="DIR",
        help="directory for trajectory and command-log CSVs (config [twin] record_dir; default ./recordings)",
    )
    parser.add_argument("--map", metavar="FILE", help="GeoJSON map of the flying area (docs/map.md)")


SPEC = ServiceSpec("tello-twin", __doc__, "twin", TwinConfig, add_flags=_flags)


def serve(ctx: ServiceContext[TwinConfig]) -> None:
    worldmap = load_optional_map(ctx.config.map)
    pads = load_section(PadLayout, ctx.args.config, "pads")
    try:
        Path(ctx.config.record_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"record_dir {ctx.config.record_dir}: cannot create it: {exc.strerror or exc} (use --record-dir DIR)"
        ) from None
    TwinNode(ctx.ids, ctx.config, ctx.zenoh_arg, pads, worldmap).run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
