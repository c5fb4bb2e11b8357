"""A pilot script for the token tests: `with Drone(ID) as d:` takes off, prints "flying", then waits to be killed."""

from __future__ import annotations

import sys
import time

from tello_twin import Drone

with Drone(sys.argv[1], zenoh=sys.argv[2]) as d:
    d.takeoff()
    print("flying", flush=True)
    time.sleep(120)
