"""Another revision's code as a benchmark's baseline: its services run from a `git archive` of a ref.

A cost bench measures this tree and, in the same session on the same loaded
machine, the code of a baseline ref (default `main`), so that the two figures
are comparable as a ratio. The baseline's services run from a temporary copy
of that ref; the interpreter and its packages stay this .venv's.
`PYTHONSAFEPATH` keeps the working directory (this tree) off `sys.path` and
`PYTHONPATH` puts the copy first, so `python -m services.sim` is the baseline's.
"""

from __future__ import annotations

import argparse
import subprocess
import tarfile
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextmanager
def checkout(ref: str) -> Iterator[Path]:
    """A temporary copy of `ref`'s tree (removed afterwards); CalledProcessError for an unknown ref."""
    with tempfile.TemporaryDirectory(prefix=f"bench-baseline-{ref.replace('/', '_')}-") as tmp:
        archive = Path(tmp) / "tree.tar"
        subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), ref], check=True, timeout=60)
        tree = Path(tmp) / "tree"
        with tarfile.open(archive) as tar:
            tar.extractall(tree, filter="data")
        yield tree


def code_env(tree: Path | None) -> dict[str, str]:
    """The environment that makes `python -m services.<name>` run `tree`'s code (none: this tree's)."""
    if tree is None:
        return {}
    return {"PYTHONSAFEPATH": "1", "PYTHONPATH": str(tree)}


def revision(ref: str = "HEAD") -> str:
    """`ref`'s short commit id, for the report."""
    out = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", ref], capture_output=True, text=True, timeout=30
    )
    return out.stdout.strip() or ref


def add_flag(parser: argparse.ArgumentParser) -> None:
    """The cost benches' --baseline REF flag."""
    parser.add_argument(
        "--baseline", metavar="REF", default="main", help="measure REF's code too (default main; 'none': not)"
    )


def measure_too(result: dict[str, object], ref: str, run: Callable[[Path], dict[str, object]]) -> None:
    """Unless `ref` is 'none': `run` once more on `ref`'s code, into result["baseline"], and which code
    that was into result["baseline_code"]."""
    if ref == "none":
        return
    with checkout(ref) as tree:
        result["baseline"] = run(tree)
    commit = revision(ref)
    result["baseline_code"] = (
        commit if commit.startswith(ref) or ref.startswith(commit) else f"{ref} {commit}"
    )


def runs(result: dict[str, object]) -> dict[str, dict[str, object]]:
    """A result's runs to report side by side: "this tree", then the baseline's where it was measured."""
    out: dict[str, dict[str, object]] = {"this tree": result}
    base = result.get("baseline")
    if isinstance(base, dict):
        out[str(result["baseline_code"])] = base
    return out
