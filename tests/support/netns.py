"""Network namespaces for the tests that stand machines or Wi-Fi adapters apart (root only)."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from tests.support.processes import Processes


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


def inside(ns: str | None) -> list[str]:
    """The prefix that runs a command in namespace `ns` (none: on this host)."""
    return ["ip", "netns", "exec", ns] if ns else []


@contextmanager
def made_namespaces(procs: Processes, *names: str) -> Iterator[None]:
    """Namespaces `names` for the block, deleted after it once every process of `procs` is stopped;
    the test is skipped where this host does not permit making them."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command")
    try:
        ip("netns", "add", names[0])
    except (subprocess.CalledProcessError, OSError) as exc:
        pytest.skip(f"`ip netns add` is not permitted here: {getattr(exc, 'stderr', b'')!r}")
    try:
        for name in names[1:]:
            ip("netns", "add", name)
        yield
    finally:
        procs.stop_all()
        for name in names:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
