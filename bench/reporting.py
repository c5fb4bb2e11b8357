"""What a benchmark reports: bench/results/<name>.json with the machine's description, tables, CDF plots."""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np

RESULTS = Path(__file__).resolve().parents[1] / "bench" / "results"


def zenoh_version() -> str:
    """The installed eclipse-zenoh distribution's version (the module itself has no __version__)."""
    return importlib.metadata.version("eclipse-zenoh")


class Machine(TypedDict):
    """Where and when a result was measured, under "machine" in every result file."""

    cores: int | None
    load_avg_1_5_15: list[float]
    python: str
    zenoh: str
    utc: str


def machine() -> Machine:
    load = os.getloadavg()
    return {
        "cores": os.cpu_count(),
        "load_avg_1_5_15": [round(x, 2) for x in load],
        "python": platform.python_version(),
        "zenoh": zenoh_version(),
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def write_result(name: str, data: Mapping[str, object]) -> Path:
    """bench/results/<name>.json, with the machine's description under "machine"."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps({**data, "machine": machine()}, indent=2) + "\n")
    return path


def figures(value: object) -> dict[str, float]:
    """A result's mapping of names to figures (percentiles, % per process), read back for a report."""
    assert isinstance(value, dict)
    return {str(k): float(v) for k, v in value.items()}


def threads_line(threads: Mapping[str, Mapping[str, float]], order: Sequence[str] = ()) -> str:
    """`router rx 4.7 tx 2.4 | sim python 14.0 tx 1.4 | ...`: each process's CPU % by kind of thread,
    the kinds under 0.1 % left out."""
    names = [*(n for n in order if n in threads), *(n for n in threads if n not in order)]
    return " | ".join(
        f"{n} " + " ".join(f"{kind} {v:g}" for kind, v in threads[n].items() if v >= 0.1) for n in names
    )


def print_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[object]], left: int = 1) -> None:
    """A plain-text table; the first `left` columns are aligned left, the others right."""
    cells = [[_fmt(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[k]) for r in cells)) if cells else len(h) for k, h in enumerate(headers)]

    def line(values: Sequence[str]) -> str:
        return "  ".join(
            v.ljust(w) if k < left else v.rjust(w) for k, (v, w) in enumerate(zip(values, widths))
        )

    print(f"\n{title}")
    print(line(headers))
    print(line(["-" * w for w in widths]))
    for r in cells:
        print(line(r))


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def plot_cdf(name: str, series: dict[str, Sequence[float]], title: str, xlabel: str = "ms") -> Path | None:
    """bench/results/<name>.png: the cumulative distribution of each series (log x), for comparing tails."""
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, values in series.items():
        if not len(values):
            continue
        a = np.sort(np.asarray(values, dtype=float))
        ax.plot(np.clip(a, 1e-3, None), np.arange(1, len(a) + 1) / len(a), label=f"{label} (n={len(a)})")
    ax.set_xscale("log")
    # plain numbers, and of the minor ticks only 2x and 5x: the default writes every minor tick as
    # 3x10^-1, 4x10^-1 ..., which overlap
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:e}"[0] in "25" else ""))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction")
    ax.grid(True, which="both", alpha=0.3)
    ax.axhline(0.99, color="grey", lw=0.8, ls=":")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{name}.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
