"""tello-router: a Zenoh router from a JSON5 config file (zenohd with the same file is a drop-in).

Default: listen on tcp/127.0.0.1:7447 with multicast scouting off, so that
nothing leaves loopback.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import zenoh

from common.cli import LOG_FORMAT, fail, stop_event

log = logging.getLogger("tello.router")
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def router_config(
    config_file: str | None, listen: list[str] | None, connect: list[str] | None
) -> zenoh.Config:
    if config_file:
        if not Path(config_file).is_file():
            fail(f"--config {config_file}: no such file")
        try:
            conf = zenoh.Config.from_file(config_file)
        except Exception as exc:
            fail(f"--config {config_file}: invalid Zenoh config: {exc}")
    else:
        conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    if listen or not config_file:
        conf.insert_json5("listen/endpoints", json.dumps(listen or [DEFAULT_LISTEN]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
        conf.insert_json5("connect/timeout_ms", "-1")
        conf.insert_json5(
            "connect/retry",
            json.dumps({"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 1.5}),
        )
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="tello-router", description=__doc__.splitlines()[0])
    parser.add_argument("--config", metavar="FILE", help="Zenoh JSON5 router config (as for zenohd -c)")
    parser.add_argument(
        "--listen", nargs="+", metavar="ENDPOINT", help=f"endpoints to listen on (default {DEFAULT_LISTEN})"
    )
    parser.add_argument("--connect", nargs="+", metavar="ENDPOINT", help="other routers to connect to")
    parser.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format=LOG_FORMAT, stream=sys.stderr)
    conf = router_config(args.config, args.listen, args.connect)
    stop = stop_event()
    zenoh.try_init_log_from_env()
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        fail(f"cannot start the router: {exc}")
    try:
        log.info("router %s listening on %s", session.zid(), conf.get_json("listen/endpoints"))
        stop.wait()
    finally:
        session.close()
        log.info("router stopped")


if __name__ == "__main__":
    main()
