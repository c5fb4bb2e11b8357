"""A secured router for a test (deploy/secure_setup.py on a free port) and its users' client configs."""

from __future__ import annotations

import json
from pathlib import Path

import zenoh

from deploy.secure_setup import Pilot, SecureFiles, ensure
from tests.support.net import free_tcp_port, wait_for_port
from tests.support.processes import Processes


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
