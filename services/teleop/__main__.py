"""tello-teleop: keyboard pilot and cockpit for one or more drones."""

from __future__ import annotations

import logging
import os
import signal
import sys
from pathlib import Path

from common.cli import LOG_FORMAT, base_parser, drone_ids, fail, run_main
from common.config import load_section
from services.teleop.app import CockpitApp
from services.teleop.cmdlog import CommandLog
from services.teleop.config import TeleopConfig
from services.teleop.keymap import KeymapError, build_keymap
from services.teleop.model import Fleet
from services.teleop.node import TeleopNode

log = logging.getLogger(__name__)

RUN_LOG = "teleop-run.log"  # beside run_all.sh's <service>.log files, which are the supervisor's to write


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # until the cockpit takes SIGTERM over: close the session on the way out


def _main() -> int:
    parser = base_parser("tello-teleop", __doc__.splitlines()[0])
    parser.add_argument(
        "--log-dir",
        default="logs",
        metavar="DIR",
        help=f"where the command-log CSV and {RUN_LOG} go (default: ./logs)",
    )
    parser.add_argument(
        "--step-mode", action="store_true", help="start in step mode (one move per key press)"
    )
    args = parser.parse_args()
    ids = drone_ids(args)
    cfg = load_section(TeleopConfig, args.config, "teleop", {"step_mode": True if args.step_mode else None})
    try:
        keymap = build_keymap(cfg.keys)
    except KeymapError as exc:
        fail(f"config [teleop] {exc}")
    if not sys.stdin.isatty() or not sys.stdout.isatty():
        fail("tello-teleop needs a terminal (run it in a terminal, ssh -t or tmux)")
    try:
        cmdlog = CommandLog(args.log_dir)
    except OSError as exc:
        fail(f"--log-dir {args.log_dir}: {exc.strerror}")
    # The screen belongs to the cockpit: log lines go to a file next to the command log.
    logging.basicConfig(
        level=getattr(logging, args.log_level), format=LOG_FORMAT, filename=str(Path(args.log_dir) / RUN_LOG)
    )
    fleet = Fleet(ids, trail_limit=cfg.trail_points)
    node = TeleopNode(ids, args.zenoh, fleet, cmdlog, poll_s=cfg.status_poll_s)
    log.info("teleop: ids %s, command log %s", ", ".join(ids), cmdlog.path)
    signal.signal(signal.SIGTERM, _interrupt)
    node.start()
    try:
        CockpitApp(ids, cfg, keymap, node, fleet).run()
    finally:
        node.close()
        cmdlog.close()
    return 0


def main() -> None:
    try:
        run_main(_main)
    except SystemExit as exc:
        # Everything is closed by now. Skip the interpreter's finalization: under load, zenoh's
        # runtime threads may still drop our callbacks then, and a thread taking the GIL during
        # finalization aborts the process ("FATAL: exception not rethrown", seen 1 run in ~20).
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":
    main()
