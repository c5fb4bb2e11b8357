"""A stand-in pilot for the reliability and driver tests: holds a controller token and, optionally, a stick.

`python -m tests.reliability.controller --zenoh E --id 1 --name pilot --rc "0 30 0 0"` opens its
session with the controllers' short lease (common.session.CONTROLLER_LEASE_MS, so that a frozen
pilot loses its token within it), declares tello/<id>/alive/control/<name> and, with --rc, puts
that rc command 10 times a second, like a pilot holding the stick. SIGTERM stops it.
"""

from __future__ import annotations

import argparse
import logging

from common import keys
from common.cli import run_main, setup_logging, stop_event
from common.session import CONTROLLER_LEASE_MS, open_session

log = logging.getLogger(__name__)


def _main() -> int:
    parser = argparse.ArgumentParser(prog="controller")
    parser.add_argument("--zenoh", required=True)
    parser.add_argument("--id", default="1")
    parser.add_argument("--name", default="pilot")
    parser.add_argument("--rc", help="stick values `a b c d` put as rc 10 times a second")
    parser.add_argument("--period", type=float, default=0.1)
    args = parser.parse_args()
    setup_logging("INFO")
    stop = stop_event()
    with open_session(args.zenoh, lease_ms=CONTROLLER_LEASE_MS) as session:
        token = session.liveliness().declare_token(keys.alive_control(args.id, args.name))
        log.info("drone %s: controller %s holds its token", args.id, args.name)
        stick = f"rc {args.rc}".encode() if args.rc else None
        while not stop.wait(args.period):
            if stick is not None:
                session.put(keys.cmd(args.id), stick)
        token.undeclare()
    return 0


if __name__ == "__main__":
    run_main(_main)
