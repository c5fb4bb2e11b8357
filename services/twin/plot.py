"""tello-plot: a PNG of a twin trajectory, top-down and height over time, optionally against truth and a route.

    tello-plot recordings/1/1-20261213-101500-trajectory.csv [--truth truth.csv] [--route routes/r.csv] [-o out.png]

The trajectory is a twin recording (validated by its loader). The truth and
route files are any CSV with `x` and `y` columns (`z` and `t` used when
present; lines starting with `#` are skipped), such as a sim-truth log or an
RRN route file; a route's `cmd` column labels its waypoints. Needs the
optional `plot` extra (matplotlib). With a route, a third panel shows how
near the trajectory came to each route point (for an RRN repeat: the
deviation per command).
"""

from __future__ import annotations

import argparse
import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

from common.cli import fail, run_main
from services.twin.recording import RecordingFileError, TrajectoryRow, load_trajectory


@dataclass
class Track:
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    z: list[float] = field(default_factory=list)
    t: list[float] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)


def read_xy_csv(path: Path) -> Track:
    """Any CSV with x and y columns; ValueError naming the file and line of a bad value."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read: {exc}") from None
    numbered = [
        (n, line) for n, line in enumerate(lines, start=1) if line.strip() and not line.startswith("#")
    ]
    if not numbered:
        raise ValueError(f"{path}: empty")
    reader = csv.DictReader([line for _, line in numbered])
    columns = reader.fieldnames or []
    if "x" not in columns or "y" not in columns:
        raise ValueError(f"{path}:{numbered[0][0]}: needs x and y columns, got {','.join(columns)}")
    track = Track()
    for (lineno, _), row in zip(numbered[1:], reader):
        try:
            track.x.append(float(row["x"]))
            track.y.append(float(row["y"]))
            track.z.append(float(row["z"]) if row.get("z") not in (None, "") else math.nan)
            track.t.append(float(row["t"]) if row.get("t") not in (None, "") else math.nan)
        except (TypeError, ValueError):
            raise ValueError(f"{path}:{lineno}: x, y, z and t must be numbers") from None
        track.labels.append(row.get("cmd") or "")
    return track


def closest_approach(rows: list[TrajectoryRow], route: Track) -> list[float]:
    """For each route point, how near the trajectory came to it (3D where the route has z), m."""
    out = []
    for x, y, z in zip(route.x, route.y, route.z):
        out.append(
            min(
                math.dist((x, y), (r.x, r.y)) if math.isnan(z) else math.dist((x, y, z), (r.x, r.y, r.z))
                for r in rows
            )
        )
    return out


def plot(trajectory: Path, out: Path, truth: Path | None = None, route: Path | None = None) -> Path:
    try:
        import matplotlib
    except ImportError:
        fail("tello-plot needs matplotlib: pip install 'tello-twin[plot]'")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = load_trajectory(trajectory)
    if not rows:
        raise ValueError(f"{trajectory}: no points to plot")
    t0 = rows[0].t
    rt = read_xy_csv(route) if route is not None else None
    if rt is None:
        fig, (top, side) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1, 1.3]})
    else:
        fig, (top, side, dev) = plt.subplots(1, 3, figsize=(15, 5), gridspec_kw={"width_ratios": [1, 1.3, 1]})
    # Top-down as seen from above: x (forward) up the page, y (left) to the left.
    top.plot([-r.y for r in rows], [r.x for r in rows], "b-", lw=1.5, label="twin")
    side.plot([r.t - t0 for r in rows], [r.z for r in rows], "b-", lw=1.5, label="twin")
    if truth is not None:
        tr = read_xy_csv(truth)
        top.plot([-v for v in tr.y], tr.x, "k-", lw=1, alpha=0.7, label="truth")
        if not all(math.isnan(v) for v in tr.t):
            side.plot([v - t0 for v in tr.t], tr.z, "k-", lw=1, alpha=0.7, label="truth")
    if rt is not None:
        top.plot([-v for v in rt.y], rt.x, "o--", color="tab:orange", ms=4, lw=1, label="route")
        for x, y, label in zip(rt.x, rt.y, rt.labels):
            if label:
                top.annotate(label, (-y, x), fontsize=7, xytext=(3, 3), textcoords="offset points")
        misses = closest_approach(rows, rt)
        dev.bar(range(len(misses)), misses, color="tab:orange")
        dev.set_xticks(
            range(len(misses)),
            [lb or str(k) for k, lb in enumerate(rt.labels)],
            rotation=60,
            fontsize=7,
            ha="right",
        )
        dev.set_ylabel("closest approach (m)")
        dev.set_title("deviation per route point")
        dev.grid(True, axis="y", alpha=0.3)
    top.set_xlabel("-y (m, right)")
    top.set_ylabel("x (m, forward)")
    top.set_aspect("equal", adjustable="datalim")
    top.set_title("top-down")
    side.set_xlabel("t (s since the first point)")
    side.set_ylabel("z (m)")
    side.set_title("height")
    for ax in (top, side):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(trajectory.name, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _main() -> int:
    parser = argparse.ArgumentParser(prog="tello-plot", description=__doc__.splitlines()[0])
    parser.add_argument("trajectory", type=Path, help="twin trajectory CSV")
    parser.add_argument("--truth", type=Path, help="CSV with the true path (x, y[, z, t])")
    parser.add_argument("--route", type=Path, help="RRN route CSV (or any CSV with x, y)")
    parser.add_argument("-o", "--out", type=Path, help="PNG to write (default: next to the trajectory)")
    args = parser.parse_args()
    out = args.out or args.trajectory.with_suffix(".png")
    try:
        plot(args.trajectory, out, args.truth, args.route)
    except (RecordingFileError, ValueError) as exc:
        fail(str(exc))
    print(f"wrote {out}")
    return 0


def main() -> None:
    run_main(_main)


if __name__ == "__main__":
    main()
