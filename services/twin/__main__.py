"""tello-twin: the digital twin of one or many Tellos (pose, flight state, recordings, pose queries)."""

from __future__ import annotations

from pathlib import Path

from common.cli import base_parser, drone_ids, fail, run_main, setup_logging, stop_event
from common.config import load_section
from common.pads import PadLayout
from common.session import open_session_until
from services.twin.config import TwinConfig
from services.twin.node import TwinNode


def _main() -> int:
    parser = base_parser("tello-twin", __doc__.splitlines()[0])
    parser.add_argument(
        "--record-dir",
        metavar="DIR",
        help="directory for trajectory and command-log CSVs (config [twin] record_dir; default ./recordings)",
    )
    parser.add_argument("--map", metavar="FILE", help="GeoJSON map of the flying area (docs/map.md)")
    args = parser.parse_args()
    setup_logging(args.log_level)
    ids = drone_ids(args)
    cfg = load_section(TwinConfig, args.config, "twin", {"record_dir": args.record_dir, "map": args.map})
    worldmap = None
    if cfg.map is not None:
        from common.worldmap import MapError, load_map  # shapely: paid only with a map

        try:
            worldmap = load_map(cfg.map)
        except MapError as exc:
            fail(f"{exc} (fix the map or leave out --map)")
    pads = load_section(PadLayout, args.config, "pads")
    try:
        Path(cfg.record_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(f"record_dir {cfg.record_dir}: cannot create it: {exc.strerror or exc} (use --record-dir DIR)")
    stop = stop_event()
    with open_session_until(stop, args.zenoh) as session:
        if session is not None:
            TwinNode(session, ids, cfg, pads, worldmap).run(stop)
    return 0


def main() -> None:
    run_main(_main)


if __name__ == "__main__":
    main()
