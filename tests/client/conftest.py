"""One stack for the client tests: a real router, the sim (drones 1..10), one driver and one twin for them.

The module's tests share it (pytest-xdist --dist loadscope keeps a module on
one worker) and each test flies its own drones, so they do not disturb each
other; every process is stopped by pid when the module ends, even on failure.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import zenoh

from tello_twin import Connection
from tests.support import Processes, Stack, client_config, start_router, wait_until

IDS = [str(n) for n in range(1, 11)]
GRACE_S = 1.0
CAMERA = (160, 120)  # small, so that a camera test costs this loaded machine little


@dataclass
class ClientStack:
    stack: Stack
    router: str
    conn: Connection

    def truth(self, drone: str):  # type: ignore[no-untyped-def]
        last = self.stack.truth[drone].last()
        assert last is not None
        return last


@pytest.fixture(scope="module")
def cstack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ClientStack]:
    procs = Processes(tmp_path_factory.mktemp("client-stack"))
    failed = True
    try:
        router = start_router(procs)
        with zenoh.open(client_config(router)) as session:
            stack = Stack.start(procs, router, ids=IDS, session=session)
            stack.start_sim("--camera-size", f"{CAMERA[0]}x{CAMERA[1]}")
            stack.start_driver("--grace", str(GRACE_S))
            stack.service("twin")
            conn = Connection(router)
            try:
                wait_until(
                    lambda: all(_pose_ok(conn, i) for i in IDS), 20.0, interval=0.2, what="the twin's poses"
                )
                yield ClientStack(stack, router, conn)
                failed = False
            finally:
                conn.close()
    finally:
        if failed:
            print(procs.dump_logs())
        procs.stop_all()


def _pose_ok(conn: Connection, drone: str) -> bool:
    from common import keys

    return any(r.ok is not None for r in conn.session.get(keys.twin_pose(drone), timeout=1.0))
