"""A secured router for a test (deploy/secure_setup.py on a free port), its users' client configs, and
a drone flown through it: sim and driver on their own configs, and who of two users may fly it."""

from __future__ import annotations

import json
import time
from pathlib import Path

import zenoh

from common import keys
from common.models import SimTruth, StateFrame
from deploy.secure_setup import Pilot, SecureFiles, ensure
from deploy.wiring import Layout
from tests.support.net import free_tcp_port, private_loopback_base, wait_for_port
from tests.support.processes import Processes
from tests.support.stack import start_wired
from tests.support.zenoh_io import Collector


def start_secured_router(procs: Processes, where: Path, pilots: tuple[Pilot, ...] = ()) -> SecureFiles:
    """Credentials, certificates and configs in `where`, and the router they configure, listening."""
    port = free_tcp_port()
    files = ensure(where, port, pilots=pilots)
    procs.service("deploy.router", "--config", str(files.router))
    wait_for_port(port, 15.0)
    return files


def secure_config(
    files: SecureFiles, user: str, timeout_ms: int = 3000, password: str | None = None, **tls: str
) -> zenoh.Config:
    """`user`'s client config, with a shorter connect timeout, and a password or TLS files replaced."""
    conf = zenoh.Config.from_file(str(files.clients[user]))
    conf.insert_json5("connect/timeout_ms", str(timeout_ms))
    if password is not None:
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    for name, value in tls.items():
        conf.insert_json5(f"transport/link/tls/{name}", json.dumps(value))
    return conf


def start_secured_drone(procs: Processes, files: SecureFiles, drone: str) -> None:
    """Sim and driver of `drone` on the secured router, each on its own user's client config."""
    layout = Layout(ids=[drone], sim_ip=private_loopback_base(), local_ip=private_loopback_base())
    start_wired(procs, "sim", layout, str(files.clients["sim"]), "--no-noise")
    start_wired(procs, "driver", layout, str(files.clients["driver"]))


def assert_only_the_pilot_flies(files: SecureFiles, drone: str, refused: str, pilot: str) -> None:
    """Ten takeoffs of user `refused` leave `drone` on the ground; one of user `pilot` lifts it (then lands)."""
    with (
        zenoh.open(secure_config(files, "observer")) as observer,
        zenoh.open(secure_config(files, refused)) as refused_session,
        zenoh.open(secure_config(files, pilot)) as pilot_session,
    ):
        truth = Collector(observer, keys.sim_truth(drone), SimTruth)
        state = Collector(observer, keys.state(drone), StateFrame)
        state.wait_for(lambda f: True, 30.0, what=f"state of drone {drone} published by the driver")
        for _ in range(10):
            refused_session.put(keys.cmd(drone), b"takeoff")
            time.sleep(0.2)
        time.sleep(1.5)  # a takeoff that got through would have lifted the drone by now
        assert not any(t.flying or t.z > 0.1 for t in truth.snapshot())
        pilot_session.put(keys.cmd(drone), b"takeoff")
        truth.wait_for(lambda t: t.flying and t.z > 0.5, 20.0, what=f"{pilot}'s takeoff")
        pilot_session.put(keys.cmd(drone), b"land")
        truth.close()
        state.close()
