"""Twin accuracy with mission pads laid under the route, beside the same flights without pad fixes.

The thesis's three routes (tests/twin/routes.py: its rectangle with and
without stops and Table 7.1's L) and a long loop of our own (a 4 m x 2 m
rectangle flown twice, 24 m) are flown in the sim's pure model with its
default noise on a simulated clock, as bench/twin_accuracy.py flies them,
by an EDU that turns detection on (`mon`) before take-off. Up to eight pads
lie on the route's corners and along its sides (the SDK knows m1-m8; the
sim's default pad noise and misses). Each seed flies every route twice:
once with a twin that knows the layout and fuses each fix, once with
today's twin without a layout, which gets the same frames and ignores their
pad fields. Same seed, same flight: the truths of the two runs are checked
to agree. Every figure is the mean over --seeds runs (seeds B..B+N-1, B the
--seed-base, 0 unless given: a second set shows a change was not tuned to the first);
`worst_*` is the worst, `p90_*` the 90th percentile, `final_errors_m` each
seed's. The final error is after landing, in 3D. The goal (issue 15): a
route's mean final error <= 3 cm; the table also counts the seeds within it.

    python bench/pad_accuracy.py [--seeds 20] [--seed-base 0]
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import reporting  # noqa: E402
from common.pads import Pad, PadLayout  # noqa: E402
from tests.twin import routes  # noqa: E402

GOAL_M = 0.03
MON = routes.Cmd("mon")

# Top-down, x forward and y left (right is -y): the pads on each route's corners and along its sides.
_RECTANGLE = ((0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (2.0, -1.0), (1.0, -1.0), (0.0, -1.0))
_L = ((0.0, 0.0), (0.9, 0.0), (1.8, 0.0), (1.8, -0.5), (1.2, -0.5), (0.6, -0.5), (0.6, -1.0), (0.0, -1.0))
_LOOP = ((0.0, 0.0), (2.0, 0.0), (4.0, 0.0), (4.0, -1.0), (4.0, -2.0), (2.0, -2.0), (0.0, -2.0), (0.0, -1.0))

_LOOP_ONCE: list[routes.Step] = [
    routes.move("forward", 4.0),
    routes.STOP,
    routes.move("right", 2.0),
    routes.STOP,
]
_LOOP_ONCE += [routes.move("back", 4.0), routes.STOP, routes.move("left", 2.0), routes.STOP]
LONG_LOOP: list[routes.Step] = [routes.TAKEOFF, *_LOOP_ONCE, *_LOOP_ONCE, routes.LAND]

ROUTES: dict[str, tuple[list[routes.Step], tuple[tuple[float, float], ...]]] = {
    "thesis_rectangle_stops": (routes.THESIS_ROUTES["thesis_rectangle_stops"], _RECTANGLE),
    "thesis_rectangle_no_stops": (routes.THESIS_ROUTES["thesis_rectangle_no_stops"], _RECTANGLE),
    "thesis_l": (routes.THESIS_L, _L),
    "project_long_loop": (LONG_LOOP, _LOOP),
}


def layout(points: tuple[tuple[float, float], ...]) -> PadLayout:
    return PadLayout(layout=tuple(Pad(id=f"m{k + 1}", x=x, y=y) for k, (x, y) in enumerate(points)))


@dataclass
class Pair:
    path_m: float
    final_m: float
    mean_m: float
    max_m: float
    base_final_m: float
    base_mean_m: float
    base_max_m: float
    fix_share: float  # % of frames that fused a pad fix


def fly_pair(route: list[routes.Step], pads: PadLayout, seed: int) -> Pair:
    with_pads = routes.fly([MON, *route], seed=seed, pads=pads)
    without = routes.fly([MON, *route], seed=seed, pads=pads, twin_pads=False)
    a, b = with_pads.samples[-1].truth, without.samples[-1].truth
    if math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)) > 1e-9:
        raise AssertionError(f"seed {seed}: the two runs flew different flights")
    err, base = np.array(with_pads.errors()), np.array(without.errors())
    fixes = [s.pose.fix_age_s == 0.0 for s in with_pads.samples]
    return Pair(
        with_pads.path_length(),
        float(err[-1]),
        float(err.mean()),
        float(err.max()),
        float(base[-1]),
        float(base.mean()),
        float(base.max()),
        100.0 * sum(fixes) / len(fixes),
    )


def run(seeds: int = 20, seed_base: int = 0) -> dict[str, object]:
    scored: dict[str, dict[str, object]] = {}
    for name, (route, points) in ROUTES.items():
        pairs = [fly_pair(route, layout(points), seed) for seed in range(seed_base, seed_base + seeds)]

        def mean(attr: str) -> float:
            return round(float(np.mean([getattr(p, attr) for p in pairs])), 4)

        scored[name] = {
            "path_m": round(mean("path_m"), 2),
            "pads": [list(p) for p in points],
            "final_error_m": mean("final_m"),
            "mean_error_m": mean("mean_m"),
            "max_error_m": mean("max_m"),
            "worst_final_error_m": round(max(p.final_m for p in pairs), 4),
            "p90_final_error_m": round(float(np.percentile([p.final_m for p in pairs], 90)), 4),
            "final_errors_m": [round(p.final_m, 4) for p in pairs],  # per seed, in seed order
            "seeds_within_goal": sum(p.final_m <= GOAL_M for p in pairs),
            "no_pads_final_error_m": mean("base_final_m"),
            "no_pads_mean_error_m": mean("base_mean_m"),
            "no_pads_max_error_m": mean("base_max_m"),
            "no_pads_worst_final_error_m": round(max(p.base_final_m for p in pairs), 4),
            "no_pads_final_errors_m": [round(p.base_final_m, 4) for p in pairs],
            "fix_frames_pct": round(mean("fix_share"), 1),
            "goal_met": mean("final_m") <= GOAL_M,
        }
    return {"routes": scored, "seeds": seeds, "seed_base": seed_base, "goal_final_error_m": GOAL_M}


def report(result: dict[str, object]) -> None:
    table: dict[str, dict[str, object]] = result["routes"]  # type: ignore[assignment]
    rows = [
        [
            name,
            r["path_m"],
            len(r["pads"]),  # type: ignore[arg-type]
            r["fix_frames_pct"],
            r["final_error_m"],
            r["p90_final_error_m"],
            r["worst_final_error_m"],
            f"{r['seeds_within_goal']}/{result['seeds']}",
            r["mean_error_m"],
            r["no_pads_final_error_m"],
            r["no_pads_worst_final_error_m"],
            r["no_pads_mean_error_m"],
            "yes" if r["goal_met"] else "NO",
        ]
        for name, r in table.items()
    ]
    reporting.print_table(
        f"Twin error vs sim truth with pads and without, mean of {result['seeds']} seeds from"
        f" {result['seed_base']} (m)",
        [
            "route",
            "path",
            "pads",
            "fix %",
            "final",
            "p90",
            "worst",
            "<=3cm",
            "mean",
            "no-pad final",
            "worst",
            "mean",
            "goal",
        ],
        rows,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="runs per route (seeds B..B+N-1)")
    parser.add_argument("--seed-base", type=int, default=0, help="B, the first seed")
    parser.add_argument("--out", default="pad_accuracy", help="results name: bench/results/<out>.json")
    args = parser.parse_args(argv)
    result = run(args.seeds, args.seed_base)
    report(result)
    print(f"wrote {reporting.write_result(args.out, result)}")


if __name__ == "__main__":
    main()
