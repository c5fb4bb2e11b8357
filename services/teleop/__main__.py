"""tello-teleop: keyboard pilot and cockpit for one or more drones."""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from pathlib import Path

from common.cli import LOG_FORMAT, fail
from common.service import ServiceContext, ServiceSpec, service_main
from services.teleop.app import CockpitApp
from services.teleop.cmdlog import CommandLog
from services.teleop.config import TeleopConfig
from services.teleop.keymap import KeymapError, build_keymap
from services.teleop.model import Fleet
from services.teleop.node import TeleopNode

log = logging.getLogger(__name__)

RUN_LOG = "teleop-run.log"  # beside run_all.sh's <service>.log files, which are the supervisor's to write


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--log-dir",
        default="logs",
        metavar="DIR",
        help=f"where the command-log CSV and {RUN_LOG} go (default: ./logs)",
    )
    parser.add_argument(
        "--step-mode",
        dest="step_mode",
        action="store_true",
        default=None,
        help="start in step mode (one move per key press)",
    )


SPEC = ServiceSpec("tello-teleop", __doc__, "teleop", TeleopConfig, add_flags=_flags)


def serve(ctx: ServiceContext[TeleopConfig]) -> None:
    cfg, log_dir = ctx.config, ctx.args.log_dir
    try:
        keymap = build_keymap(cfg.keys)
    except KeymapError as exc:
        fail(f"config [teleop] {exc}")
    if not sys.stdin.isatty() or not sys.stdout.isatty():
        fail("tello-teleop needs a terminal (run it in a terminal, ssh -t or tmux)")
    try:
        cmdlog = CommandLog(log_dir)
    except OSError as exc:
        fail(f"--log-dir {log_dir}: {exc.strerror}")
    # The screen belongs to the cockpit: log lines go to a file next to the command log.
    logging.basicConfig(
        level=logging.getLogger().level, format=LOG_FORMAT, filename=str(Path(log_dir) / RUN_LOG), force=True
    )
    fleet = Fleet(ctx.ids, trail_limit=cfg.trail_points)
    node = TeleopNode(ctx.ids, cfg, ctx.zenoh_arg, fleet, cmdlog)
    app = CockpitApp(ctx.ids, cfg, keymap, node, fleet)
    log.info("teleop: ids %s, command log %s", ", ".join(ctx.ids), cmdlog.path)
    threading.Thread(target=_quit_on, args=(ctx.stop, app), name="teleop-stop", daemon=True).start()
    node.start()
    try:
        app.run()
    finally:
        node.close()
        cmdlog.close()


def _quit_on(stop: threading.Event, app: CockpitApp) -> None:
    """SIGTERM (or SIGINT outside the cockpit's raw terminal) quits the cockpit as its quit key would."""
    stop.wait()
    try:
        app.call_from_thread(app.exit)
    except RuntimeError:
        pass  # the app has ended by itself


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
