"""Twin accuracy on the thesis's three routes, against the sim's truth, with the thesis's estimator as the baseline.

The sim's pure model (default noise: velocity noise, hover jitter, slow drift)
and the twin's DroneTwin run in-process on a simulated clock (bench/flight.py),
so a run takes seconds and is reproducible by seed. Every figure is the mean
over --seeds runs (seeds 0..N-1); `worst_final_error_m` is the worst of them.

Routes: the thesis's three (bench/flight.py) and an extra diagonal one.
Path length is the truth's 3D path, take-off and landing included.

Baseline ("thesis"): a fixed 100 ms step per frame whatever the real gap,
and the frame's speed taken as |vx| + |vy| (Manhattan) along the dominant
body axis (the flight state MovingForwards/Left/...), so noise on the other
axis always adds distance; height from `h`.

    python bench/twin_accuracy.py [--seeds 5] [--no-plots]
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

from bench import flight, harness  # noqa: E402
from common.models import StateFrame  # noqa: E402
from services.sim.config import SimConfig  # noqa: E402

TRANSITION_MARGIN_S = 0.3  # frames this close to a truth state change are not scored


class ThesisEstimator:
    """The thesis's dead reckoning: x += (|vx| + |vy|) * 0.1 along the way the drone is moving."""

    STEP_S = 0.1

    def __init__(self) -> None:
        self.x = 0.0
        self.y = 0.0

    def update(self, frame: StateFrame) -> tuple[float, float, float]:
        forward, left = frame.vgx * 0.1, -frame.vgy * 0.1  # dm/s -> m/s; the SDK's y points right
        speed = abs(forward) + abs(left)
        if speed > 0.0:
            if abs(forward) >= abs(left):
                bf, bl = math.copysign(1.0, forward), 0.0
            else:
                bf, bl = 0.0, math.copysign(1.0, left)
            psi = math.radians(-frame.yaw)  # the Tello's yaw is clockwise positive
            self.x += speed * self.STEP_S * (math.cos(psi) * bf - math.sin(psi) * bl)
            self.y += speed * self.STEP_S * (math.sin(psi) * bf + math.cos(psi) * bl)
        return self.x, self.y, frame.h / 100.0


@dataclass
class RouteScore:
    path_m: float
    final_error_m: float
    mean_error_m: float
    max_error_m: float
    baseline_final_error_m: float
    baseline_mean_error_m: float
    flight_state_agreement: float  # % of scored frames


def score(f: flight.Flight) -> RouteScore:
    truth = np.array([[s.truth.x, s.truth.y, s.truth.z] for s in f.samples])
    twin = np.array([[s.pose.x, s.pose.y, s.pose.z] for s in f.samples])
    base = np.array([s.other for s in f.samples])
    err = np.linalg.norm(twin - truth, axis=1)
    base_err = np.linalg.norm(base - truth, axis=1)
    path = float(np.linalg.norm(np.diff(truth, axis=0), axis=1).sum())
    t = np.array([s.truth.t for s in f.samples])
    states = [s.truth.flight_state for s in f.samples]
    changes = [t[k] for k in range(1, len(states)) if states[k] != states[k - 1]]
    scored = agree = 0
    for k, s in enumerate(f.samples):
        if any(abs(t[k] - c) <= TRANSITION_MARGIN_S for c in changes):
            continue
        scored += 1
        agree += s.pose.flight_state == s.truth.flight_state
    return RouteScore(path, float(err[-1]), float(err.mean()), float(err.max()),
                      float(base_err[-1]), float(base_err.mean()), 100.0 * agree / max(scored, 1))


def plot(name: str, f: flight.Flight, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth = np.array([[s.truth.x, s.truth.y] for s in f.samples])
    twin = np.array([[s.pose.x, s.pose.y] for s in f.samples])
    base = np.array([s.other[:2] for s in f.samples if s.other is not None])
    fig, ax = plt.subplots(figsize=(5, 6))
    # Top-down with x forward pointing up and y left pointing left, as seen from above.
    ax.plot(-truth[:, 1], truth[:, 0], "k-", lw=2, label="sim truth")
    ax.plot(-twin[:, 1], twin[:, 0], "b--", lw=1.5, label="twin")
    ax.plot(-base[:, 1], base[:, 0], "r:", lw=1.5, label="thesis estimator")
    ax.set_xlabel("-y (m, right)")
    ax.set_ylabel("x (m, forward)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{name}: twin vs truth (top-down)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def run(seeds: int = 5, plots: bool = True) -> dict[str, object]:
    routes: dict[str, dict[str, float]] = {}
    for name, route in flight.ROUTES.items():
        scores = []
        for seed in range(seeds):
            f = flight.fly(route, sim=SimConfig(seed=seed), other=ThesisEstimator(), seed=seed)
            scores.append(score(f))
            if plots and seed == 0:
                harness.RESULTS.mkdir(parents=True, exist_ok=True)
                plot(name, f, harness.RESULTS / f"twin_accuracy_{name}.png")

        def mean(attr: str) -> float:
            return round(float(np.mean([getattr(s, attr) for s in scores])), 4)

        path = mean("path_m")
        routes[name] = {
            "path_m": round(path, 3),
            "final_error_m": mean("final_error_m"),
            "mean_error_m": mean("mean_error_m"),
            "max_error_m": mean("max_error_m"),
            "baseline_final_error_m": mean("baseline_final_error_m"),
            # On a diagonal no one state of the thesis's table is right, so it is not scored there.
            "flight_state_agreement": round(mean("flight_state_agreement"), 1) if name in flight.THESIS_ROUTES else None,
            "baseline_mean_error_m": mean("baseline_mean_error_m"),
            "final_error_pct_of_path": round(100.0 * mean("final_error_m") / path, 2),
            "max_error_pct_of_path": round(100.0 * mean("max_error_m") / path, 2),
            "improvement_final": round(mean("baseline_final_error_m") / max(mean("final_error_m"), 1e-4), 1),
            "worst_final_error_m": round(max(s.final_error_m for s in scores), 4),
        }
    return {"routes": routes, "seeds": seeds}


def report(result: dict[str, object]) -> None:
    routes: dict[str, dict[str, float]] = result["routes"]  # type: ignore[assignment]
    rows = [[name, r["path_m"], r["final_error_m"], r["mean_error_m"], r["max_error_m"],
             r["max_error_pct_of_path"], r["baseline_final_error_m"], f"x{r['improvement_final']}",
             r["flight_state_agreement"]] for name, r in routes.items()]
    harness.print_table(f"Twin accuracy vs sim truth, mean of {result['seeds']} seeds (m)",
                        ["route", "path", "final", "mean", "max", "max %path", "thesis final", "better",
                         "state agree %"], rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="runs per route (seeds 0..N-1)")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--quick", action="store_true", help="3 seeds")
    args = parser.parse_args(argv)
    result = run(3 if args.quick else args.seeds, not args.no_plots)
    report(result)
    print(f"wrote {harness.write_result('twin_accuracy', result)}")


if __name__ == "__main__":
    main()
