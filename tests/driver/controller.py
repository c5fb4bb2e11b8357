"""A minimal controller for tests: holds tello/<id>/alive/control/<name> (lease 2000 ms) until killed.

Usage: python -m tests.driver.controller ENDPOINT DRONE_ID NAME
"""

from __future__ import annotations

import sys

from common import keys
from common.cli import stop_event
from common.session import CONTROLLER_LEASE_MS, open_session


def main() -> None:
    endpoint, drone_id, name = sys.argv[1:4]
    stop = stop_event()
    with open_session(endpoint, lease_ms=CONTROLLER_LEASE_MS) as session:
        token = session.liveliness().declare_token(keys.alive_control(drone_id, name))
        print(f"holding {keys.alive_control(drone_id, name)}", flush=True)
        stop.wait()
        token.undeclare()


if __name__ == "__main__":
    main()
