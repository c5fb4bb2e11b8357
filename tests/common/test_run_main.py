"""common.cli.run_main ends a process with the code it stands for, its output flushed, in every way a main ends."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

PROGRAM = textwrap.dedent(
    """
    import sys
    from common.cli import run_main
    from common.config import ConfigError

    def main():
        print("buffered line")  # stdout is a pipe here: block-buffered, lost if the exit did not flush
        how = sys.argv[1]
        if how == "returns":
            return 3
        if how == "config":
            raise ConfigError("twin.stale_s: must be > 0")
        if how == "exit-message":
            raise SystemExit("stopped: no router")
        if how == "interrupt":
            raise KeyboardInterrupt
        if how == "crash":
            raise RuntimeError("boom")
        return None

    run_main(main)
    """
)


def run(how: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", PROGRAM, how], capture_output=True, text=True, timeout=30, check=False
    )


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("how", "code", "err"),
    [
        ("returns", 3, ""),
        ("ok", 0, ""),
        ("config", 2, "error: twin.stale_s: must be > 0\n"),
        ("exit-message", 1, "stopped: no router\n"),
        ("interrupt", 130, ""),
    ],
)
def test_the_exit_code_and_message_are_the_mains(how: str, code: int, err: str) -> None:
    done = run(how)
    assert (done.returncode, done.stdout, done.stderr) == (code, "buffered line\n", err)


@pytest.mark.timeout(60)
def test_an_unexpected_error_prints_its_traceback_and_exits_1() -> None:
    done = run("crash")
    assert done.returncode == 1
    assert done.stdout == "buffered line\n"
    assert "Traceback" in done.stderr and done.stderr.rstrip().endswith("RuntimeError: boom")
