"""tests/support/procstat: a process's CPU told apart by kind of thread (Python's, Zenoh's pools)."""

from __future__ import annotations

import os
import time

import zenoh

from tests.support import client_config
from tests.support.procstat import ProcSampler


def test_the_sampler_tells_pythons_threads_from_zenohs_pools(router: str) -> None:
    with zenoh.open(client_config(router)) as session:
        pub = session.declare_publisher("procstat/probe")
        with ProcSampler({"me": os.getpid()}) as sampler:
            end = time.monotonic() + 0.5
            while time.monotonic() < end:  # Python busy on this thread, and every put wakes Zenoh's tx
                pub.put(b"x")
        usage = sampler.usage()
        pub.undeclare()
    kinds = usage.threads["me"]
    assert kinds["python"] > 10.0, kinds  # half a second spent in Python, in a window of about that
    assert {"rx", "tx"} <= kinds.keys(), kinds
    assert not any(k[-1].isdigit() for k in kinds), kinds  # rx-0, rx-1 ... are one kind
