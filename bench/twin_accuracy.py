"""Twin accuracy on the thesis's three routes (and the project's own), against the sim's truth, beside the thesis's estimator.

The flights come from tests/twin/routes.py (the twin's accuracy test flies
the same routes): the thesis's rectangle with and without stops and Table
7.1's L, flown as its pilot flew them (rc at 0.5 m/s until Stop, sideways
and backwards, no turns); the project's own box of SDK moves and its L with
a turn; and a diagonal out and back (ours too) where the Manhattan sum goes
wrong. The sim's pure model with its default noise (velocity noise, hover
jitter, slow drift) and a DroneTwin run in-process on a simulated clock, so a
run takes seconds and is reproducible by seed. Every figure is the mean over
--seeds runs (seeds 0..N-1); `worst_final_error_m` is the worst. Path length
is the truth's 3D path, take-off and landing included.

Baseline: services.twin.estimator.ThesisEstimator (equations 6.1-6.6 as
written), fed the same state frames and the twin's flight state (its
"only while moving"), with the twin's height, so the two differ only in the
horizontal dead reckoning.

    python bench/twin_accuracy.py [--seeds 5] [--no-plots]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import reporting  # noqa: E402
from services.twin.estimator import ThesisEstimator  # noqa: E402
from tests.twin import routes  # noqa: E402

TRANSITION_MARGIN_S = 0.3  # frames this close to a truth state change are not scored

THESIS_ROUTES = routes.THESIS_ROUTES
# The project's own: its routes of tests/twin/routes.py, and a diagonal out and back, where |v_x| + |v_y|
# overstates the speed by 41 %.
EXTRA_ROUTES: dict[str, list[routes.Step]] = {
    **routes.PROJECT_ROUTES,
    "project_diagonal": [
        routes.Cmd("takeoff"),
        routes.Hold("rc -35 35 0 0", 5.0),
        routes.Hold("rc 0 0 0 0", 1.0),
        routes.Hold("rc 35 -35 0 0", 5.0),
        routes.Hold("rc 0 0 0 0", 1.0),
        routes.Cmd("land"),
    ],
}


@dataclass
class RouteScore:
    path_m: float
    final_error_m: float
    mean_error_m: float
    max_error_m: float
    baseline_final_error_m: float
    baseline_mean_error_m: float
    flight_state_agreement: float  # % of scored frames


class RouteResult(TypedDict):
    """One route's figures in bench/results/twin_accuracy.json: means over the seeds, in m unless named."""

    path_m: float
    final_error_m: float
    mean_error_m: float
    max_error_m: float
    baseline_final_error_m: float
    flight_state_agreement: float | None  # % of scored frames; None where no state of the table is right
    baseline_mean_error_m: float
    final_error_pct_of_path: float
    max_error_pct_of_path: float
    improvement_final: float  # the thesis estimator's final error over the twin's
    worst_final_error_m: float


class TwinAccuracy(TypedDict):
    routes: dict[str, RouteResult]
    seeds: int


def baseline_track(f: routes.Flight) -> np.ndarray:
    est = ThesisEstimator()
    return np.array([(*est.update(s.frame, s.pose.flight_state), s.pose.z) for s in f.samples])


def score(f: routes.Flight) -> RouteScore:
    truth = np.array([[s.truth.x, s.truth.y, s.truth.z] for s in f.samples])
    err = np.array(f.errors())
    base_err = np.linalg.norm(baseline_track(f) - truth, axis=1)
    return RouteScore(
        f.path_length(),
        float(err[-1]),
        float(err.mean()),
        float(err.max()),
        float(base_err[-1]),
        float(base_err.mean()),
        100.0 * f.agreement(TRANSITION_MARGIN_S),
    )


def plot(name: str, f: routes.Flight, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth = np.array([[s.truth.x, s.truth.y] for s in f.samples])
    twin = np.array([[s.pose.x, s.pose.y] for s in f.samples])
    base = baseline_track(f)
    fig, ax = plt.subplots(figsize=(5, 6))
    # Top-down as the thesis draws it: forward (its north) up, right (its east) to the right.
    ax.plot(-truth[:, 1], truth[:, 0], "k-", lw=2, label="sim truth")
    ax.plot(-twin[:, 1], twin[:, 0], "b--", lw=1.5, label="twin")
    ax.plot(-base[:, 1], base[:, 0], "r:", lw=1.5, label="thesis estimator")
    ax.set_xlabel("-y (m, right; the thesis's east)")
    ax.set_ylabel("x (m, forward; the thesis's north)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{name}: twin vs truth (top-down)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def run(seeds: int = 5, plots: bool = True) -> TwinAccuracy:
    scored: dict[str, RouteResult] = {}
    for name, route in {**THESIS_ROUTES, **EXTRA_ROUTES}.items():
        scores = []
        for seed in range(seeds):
            f = routes.fly(route, seed=seed)
            scores.append(score(f))
            if plots and seed == 0:
                reporting.RESULTS.mkdir(parents=True, exist_ok=True)
                plot(name, f, reporting.RESULTS / f"twin_accuracy_{name}.png")

        def mean(attr: str) -> float:
            return round(float(np.mean([getattr(s, attr) for s in scores])), 4)

        path = mean("path_m")
        scored[name] = {
            "path_m": round(path, 3),
            "final_error_m": mean("final_error_m"),
            "mean_error_m": mean("mean_error_m"),
            "max_error_m": mean("max_error_m"),
            "baseline_final_error_m": mean("baseline_final_error_m"),
            # On a diagonal no one state of the thesis's table is right, so it is not scored there.
            "flight_state_agreement": round(mean("flight_state_agreement"), 1)
            if name != "project_diagonal"
            else None,
            "baseline_mean_error_m": mean("baseline_mean_error_m"),
            "final_error_pct_of_path": round(100.0 * mean("final_error_m") / path, 2),
            "max_error_pct_of_path": round(100.0 * mean("max_error_m") / path, 2),
            "improvement_final": round(mean("baseline_final_error_m") / max(mean("final_error_m"), 1e-4), 1),
            "worst_final_error_m": round(max(s.final_error_m for s in scores), 4),
        }
    return {"routes": scored, "seeds": seeds}


def report(result: TwinAccuracy) -> None:
    rows = [
        [
            name,
            r["path_m"],
            r["final_error_m"],
            r["mean_error_m"],
            r["max_error_m"],
            r["max_error_pct_of_path"],
            r["baseline_final_error_m"],
            f"x{r['improvement_final']}",
            r["flight_state_agreement"],
        ]
        for name, r in result["routes"].items()
    ]
    reporting.print_table(
        f"Twin accuracy vs sim truth, mean of {result['seeds']} seeds (m)",
        ["route", "path", "final", "mean", "max", "max %path", "thesis final", "better", "state agree %"],
        rows,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="runs per route (seeds 0..N-1)")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--quick", action="store_true", help="3 seeds")
    args = parser.parse_args(argv)
    result = run(3 if args.quick else args.seeds, not args.no_plots)
    report(result)
    print(f"wrote {reporting.write_result('twin_accuracy', result)}")


if __name__ == "__main__":
    main()
