"""tello-rrn: record-and-repeat navigation over Zenoh."""

from __future__ import annotations

from common.cli import base_parser, drone_ids, run_main, setup_logging, stop_event
from common.config import load_section
from services.rrn.config import RrnConfig
from services.rrn.node import run


def _main() -> int:
    parser = base_parser(
        "tello-rrn", "Record routes flown on tello/<id>/cmd and fly them again, open or closed loop."
    )
    parser.add_argument(
        "--routes-dir", metavar="DIR", help="where route files go (default: [rrn] routes_dir, ./routes)"
    )
    args = parser.parse_args()
    setup_logging(args.log_level)
    ids = drone_ids(args)
    cfg = load_section(RrnConfig, args.config, "rrn", {"routes_dir": args.routes_dir})
    run(ids, cfg, args.zenoh, stop_event())
    return 0


def main() -> None:
    run_main(_main)


if __name__ == "__main__":
    main()
