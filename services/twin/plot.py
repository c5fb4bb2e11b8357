"""tello-plot: a PNG of twin trajectories, top-down and height over time, optionally on the map, against truth and a route.

    tello-plot recordings/1/1-20261213-101500-trajectory.csv [more.csv ...] [--map deploy/room.geojson]
               [--truth truth.csv] [--route routes/r.csv] [-o out.png]

Each trajectory is a twin recording (validated by its loader); several (one
per drone of a fleet) are drawn together. With `--map` (docs/map.md, the file
the sim, twin and guard read) the top-down panel draws the fence, the
obstacles (labelled with their heights) and the mission pads under the
tracks, and the height panel the fence's floor and ceiling. The truth and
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
from typing import TYPE_CHECKING

from common.cli import fail, run_main
from common.config import ConfigError
from common.mapfile import load_optional_map
from services.twin.recording import RecordingFileError, TrajectoryRow, load_trajectory

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from shapely.geometry import Polygon

    from common.worldmap import WorldMap

MAP_GID = "map"  # every artist of the map carries a gid `map:<kind>:<id>`, so that a test can find them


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


def _page(x: float, y: float) -> tuple[float, float]:
    """World (x forward, y left) to the top-down page: x up, y to the left."""
    return (-y, x)


def _outline(area: Polygon) -> list[list[tuple[float, float]]]:
    rings = [area.exterior, *area.interiors]
    return [[_page(x, y) for x, y in ring.coords] for ring in rings]


def draw_map(top: Axes, side: Axes, worldmap: WorldMap) -> None:
    """The map under the tracks: fence, obstacles and pads top-down; floor and ceiling in the height panel."""
    from matplotlib.patches import Polygon as Patch

    fence = worldmap.fence
    for k, ring in enumerate(_outline(fence.area)):
        top.add_patch(
            Patch(
                ring,
                closed=True,
                fill=False,
                edgecolor="k",
                lw=2.0 if fence.walls else 1.2,
                ls="-" if fence.walls else "--",
                label="fence (walls)" if fence.walls and k == 0 else "fence" if k == 0 else None,
                gid=f"{MAP_GID}:fence:{worldmap.name}",
            )
        )
    for k, ob in enumerate(worldmap.obstacles):
        top.add_patch(
            Patch(
                _outline(ob.area)[0],
                closed=True,
                facecolor="tab:red",
                edgecolor="darkred",
                alpha=0.35,
                label="obstacle" if k == 0 else None,
                gid=f"{MAP_GID}:obstacle:{ob.id}",
            )
        )
        cx, cy = _page(ob.area.centroid.x, ob.area.centroid.y)
        top.annotate(f"{ob.id}\n{ob.bottom:g}-{ob.top:g} m", (cx, cy), fontsize=7, ha="center", va="center")
    for k, pad in enumerate(worldmap.pads):
        px, py = _page(pad.x, pad.y)
        top.plot(
            [px],
            [py],
            "s",
            color="tab:green",
            ms=8,
            label="pad" if k == 0 else None,
            gid=f"{MAP_GID}:pad:{pad.id}",
        )
        top.annotate(f"m{pad.mid}", (px, py), fontsize=7, xytext=(4, 4), textcoords="offset points")
    side.axhline(
        fence.ceiling, color="k", lw=1, ls="--", label="ceiling", gid=f"{MAP_GID}:ceiling:{worldmap.name}"
    )
    side.axhline(fence.floor, color="k", lw=1, ls=":", label="floor", gid=f"{MAP_GID}:floor:{worldmap.name}")


def draw(
    trajectories: list[Path],
    truth: Path | None = None,
    route: Path | None = None,
    worldmap: WorldMap | None = None,
) -> Figure:
    """The figure: the tracks top-down and their heights over time (and the route's deviations)."""
    try:
        import matplotlib
    except ImportError:
        fail("tello-plot needs matplotlib: pip install 'tello-twin[plot]'")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks: list[tuple[Path, list[TrajectoryRow]]] = []
    for trajectory in trajectories:
        rows = load_trajectory(trajectory)
        if not rows:
            raise ValueError(f"{trajectory}: no points to plot")
        tracks.append((trajectory, rows))
    t0 = min(rows[0].t for _, rows in tracks)
    rt = read_xy_csv(route) if route is not None else None
    if rt is None:
        fig, (top, side) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1, 1.3]})
    else:
        fig, (top, side, dev) = plt.subplots(1, 3, figsize=(15, 5), gridspec_kw={"width_ratios": [1, 1.3, 1]})
    if worldmap is not None:
        draw_map(top, side, worldmap)
    several = len(tracks) > 1
    for trajectory, rows in tracks:
        label = f"twin {trajectory.stem}" if several else "twin"
        (line,) = top.plot([-r.y for r in rows], [r.x for r in rows], "-", lw=1.5, label=label)
        side.plot(
            [r.t - t0 for r in rows], [r.z for r in rows], "-", lw=1.5, color=line.get_color(), label=label
        )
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
        misses = closest_approach(tracks[0][1], rt)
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
    top.autoscale_view()
    top.set_title("top-down" + (f" on map {worldmap.name}" if worldmap is not None else ""))
    side.set_xlabel("t (s since the first point)")
    side.set_ylabel("z (m)")
    side.set_title("height")
    for ax in (top, side):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(", ".join(t.name for t in trajectories), fontsize=9)
    fig.tight_layout()
    return fig


def plot(
    trajectories: list[Path],
    out: Path,
    truth: Path | None = None,
    route: Path | None = None,
    worldmap: WorldMap | None = None,
) -> Path:
    import matplotlib.pyplot as plt

    fig = draw(trajectories, truth, route, worldmap)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _main() -> int:
    parser = argparse.ArgumentParser(prog="tello-plot", description=__doc__.splitlines()[0])
    parser.add_argument("trajectory", type=Path, nargs="+", help="twin trajectory CSV (one per drone)")
    parser.add_argument("--truth", type=Path, help="CSV with the true path (x, y[, z, t])")
    parser.add_argument("--route", type=Path, help="RRN route CSV (or any CSV with x, y)")
    parser.add_argument("--map", help="GeoJSON map (docs/map.md) to draw under the tracks")
    parser.add_argument("-o", "--out", type=Path, help="PNG to write (default: next to the trajectory)")
    args = parser.parse_args()
    out = args.out or args.trajectory[0].with_suffix(".png")
    try:
        worldmap = load_optional_map(args.map)
        plot(args.trajectory, out, args.truth, args.route, worldmap)
    except (RecordingFileError, ValueError, ConfigError) as exc:
        fail(str(exc))
    print(f"wrote {out}")
    return 0


def main() -> None:
    run_main(_main)


if __name__ == "__main__":
    main()
