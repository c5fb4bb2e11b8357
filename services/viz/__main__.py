"""tello-viz: the fleet, live in the Foxglove app, over the Foxglove WebSocket protocol."""

from __future__ import annotations

from common.cli import base_parser, drone_ids, run_main, setup_logging, stop_event
from common.config import load_section
from services.viz.config import DEFAULT_PORT, VizConfig
from services.viz.node import run


def _main() -> int:
    parser = base_parser(
        "tello-viz", "Serve the fleet's poses, state, truth and events to the Foxglove app (WebSocket)."
    )
    parser.add_argument(
        "--viz-port", type=int, metavar="PORT", help=f"WebSocket port on 127.0.0.1 (default {DEFAULT_PORT})"
    )
    args = parser.parse_args()
    setup_logging(args.log_level)
    ids = drone_ids(args)
    cfg = load_section(VizConfig, args.config, "viz", {"port": args.viz_port})
    run(ids, cfg, args.zenoh, stop_event())
    return 0


def main() -> None:
    run_main(_main)


if __name__ == "__main__":
    main()
