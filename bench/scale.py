"""Scale: N simulated drones at 10 Hz through one sim, one driver and one twin process; loss, pose lag, CPU, RSS.

For each N a fresh stack (router, `tello-sim --drones N`, `tello-driver
--drones N`, `tello-twin --drones N`) runs on private addresses. Over a
measuring window this process counts, per drone, the frames the sim sent
(its truth messages, published right after each datagram with t = send
time), the StateFrames the driver published and the Poses the twin
published. Frames are counted per drone between two anchors inside the
window: frames the driver received within 20 ms of a send (sim truth t),
so surely that send's. The driver numbers every frame it receives
(StateFrame.seq, carried by the Pose) and loopback UDP keeps order, so
between anchors seq n + j is send k + j: a seq gap is a loss after the
driver, fewer seqs than sends a loss before it. A pose's lag is its
arrival here minus its send's t. The sim reads t once per state tick,
right after sending that tick's datagrams, so at large N the lag is
understated by the time the sim takes to send them all (a few ms).
Callbacks only store bytes; decoding waits until the window is over.

    python bench/scale.py [--drones 1 10 50 100 200] [--seconds 20] [--quick]
"""

from __future__ import annotations

import argparse
import bisect
import os
import sys
import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import NotRequired, Protocol, TypedDict, TypeVar

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from bench import harness  # noqa: E402
from common import keys  # noqa: E402
from common.models import Pose, SimTruth, StateFrame  # noqa: E402

GOAL_LAG_P99_MS = 50.0
ANCHOR_S = 0.02  # a frame received this close to a send is surely that send's (frames are 100 ms apart)
SATURATED_CPU = 90.0  # % of one core: a single Python process cannot do much more (GIL)


class Tap:
    """(arrival, key, payload) of every sample, kept only while `on` is set."""

    def __init__(self) -> None:
        self.items: list[tuple[float, str, bytes]] = []
        self.on = False
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        if not self.on:
            return
        now = time.time()
        item = (now, str(sample.key_expr), sample.payload.to_bytes())
        with self._lock:
            self.items.append(item)


class _HasId(Protocol):
    id: str


M = TypeVar("M", bound=_HasId)


class ProcessProfile(TypedDict):
    samples: int
    self: list[tuple[str, float]]
    project: list[tuple[str, float]]


class Row(TypedDict):
    """One N's figures, as bench/results/scale.json holds them."""

    drones: int
    frames_sent: int
    frames_received: int
    lag_p50_ms: float
    lag_p99_ms: float
    cpu: dict[str, float]
    rss_mb: dict[str, float]
    frames_at_driver: int
    state_frames_received: int
    state_lag_p50_ms: float
    state_lag_p99_ms: float
    lag_max_ms: float
    lag_p50_first_tenth_ms: float
    lag_p50_last_tenth_ms: float
    seconds: float
    load_avg_1m: float
    profile: NotRequired[dict[str, ProcessProfile]]


class Result(TypedDict):
    rows: list[Row]
    verdict: str
    seconds: float
    # "drones": the N profiled, then each process's ProcessProfile
    profile: NotRequired[dict[str, int | ProcessProfile]]


def _by_drone(items: list[tuple[float, str, bytes]], model: type[M]) -> dict[str, list[tuple[float, M]]]:
    out: dict[str, list[tuple[float, M]]] = defaultdict(list)
    for arrival, msg in harness.decode_all([(t, p) for t, _, p in items], model):
        assert isinstance(msg, model)  # decode_all decodes into `model` (it is typed for any model)
        out[msg.id].append((arrival, msg))
    return out


def measure(n: int, seconds: float, profile: bool = False, state_tap: bool = True) -> Row:
    bases = harness.private_bases()
    ids = [str(i) for i in range(1, n + 1)]
    with harness.Stack(f"scale{n}") as stack:
        endpoint = stack.router()
        stack.service(
            "services.sim", "--drones", str(n), "--ip", bases.sim, "--port", "8889", "--state-port", "8890"
        )
        stack.service(
            "services.driver",
            "--drones",
            str(n),
            "--drone-ip",
            bases.sim,
            "--local-ip",
            bases.driver,
            "--state-port",
            "8890",
        )
        stack.service("services.twin", "--drones", str(n), "--record-dir", str(stack.procs.log_dir / "rec"))
        with harness.open_session(endpoint) as session:
            truths, frames, poses = Tap(), Tap(), Tap()
            subs = [
                session.declare_subscriber(keys.sim_truth(keys.ANY), truths),
                session.declare_subscriber(keys.twin_pose(keys.ANY), poses),
            ]
            if state_tap:
                subs.append(session.declare_subscriber(keys.state(keys.ANY), frames))
            harness.wait_alive(session, ids, "driver", timeout=60.0)
            harness.wait_alive(session, ids, "twin", timeout=60.0)
            time.sleep(2.0)  # links up and the first frames through before counting
            pids = {**stack.pids(), "bench": os.getpid()}
            profiles: list[harness.Profile] = []
            with harness.ProcSampler(pids) as sampler:
                for tap in (truths, frames, poses):
                    tap.on = True
                t_start = time.time()
                if profile:
                    # The router's work is all in Rust threads, which py-spy (Python frames) does not see.
                    targets = {k: v for k, v in pids.items() if k in ("sim", "driver", "twin")}
                    profiles = harness.profile(targets, seconds, harness.RESULTS / f"scale{n}")
                time.sleep(max(0.0, t_start + seconds - time.time()))
                t_end = time.time()
                time.sleep(0.5)  # the frames sent just before t_end are still on their way
                for tap in (truths, frames, poses):
                    tap.on = False
            usage = sampler.usage()
            stack.check_alive()
            for sub in subs:
                sub.undeclare()
    row = _row(n, truths, frames, poses, t_start, t_end, usage)
    if profiles:
        row["profile"] = {
            p.process: {"samples": p.samples, "self": p.self_top, "project": p.total_top} for p in profiles
        }
    return row


@dataclass
class DroneCount:
    sent: int = 0  # datagrams the sim sent between the first and last frame counted
    at_driver: int = 0  # of them, received by the driver (its seq numbers the frames it received)
    frames: int = 0  # StateFrames that reached this process
    poses: int = 0  # Poses that reached this process
    lag_p50_ms: float = float("nan")


def _count(
    sends: list[float],
    window: tuple[float, float],
    frames: dict[int, tuple[float, float]],
    poses: dict[int, tuple[float, float]],
    lags: list[float],
    state_lags: list[float],
) -> DroneCount:
    """Count one drone's frames between the first and the last anchor inside `window`.

    `frames` and `poses` map seq -> (driver receive time, arrival here). An
    anchor is a frame the driver received within ANCHOR_S of a send, so it
    is surely that send's. The driver numbers every frame it receives and
    UDP on loopback keeps order, so between two anchors seq n + j is send
    k + j, a seq gap is a loss after the driver, and fewer seqs than sends
    a loss before it.
    """
    recv = {seq: r for seq, (r, _) in frames.items()} | {seq: r for seq, (r, _) in poses.items()}
    anchors = [
        (seq, k)
        for seq in sorted(recv)
        if (k := _nearest(sends, recv[seq])) is not None and window[0] <= sends[k] < window[1]
    ]
    if not anchors:
        return DroneCount(sent=sum(1 for t in sends if window[0] <= t < window[1]))
    (lo, k_lo), (hi, k_hi) = anchors[0], anchors[-1]
    count = DroneCount(sent=k_hi - k_lo + 1, at_driver=hi - lo + 1)
    mine: list[float] = []
    a = 0
    for seq in range(lo, hi + 1):
        while a + 1 < len(anchors) and anchors[a + 1][0] <= seq:
            a += 1
        k = min(anchors[a][1] + seq - anchors[a][0], anchors[a + 1][1] if a + 1 < len(anchors) else k_hi)
        if seq in frames:
            count.frames += 1
            state_lags.append((frames[seq][1] - sends[k]) * 1000.0)
        if seq in poses:
            count.poses += 1
            mine.append((poses[seq][1] - sends[k]) * 1000.0)
    lags += mine
    count.lag_p50_ms = harness.percentiles(mine)["p50"]
    return count


def _row(
    n: int, truths: Tap, frames: Tap, poses: Tap, t_start: float, t_end: float, usage: harness.Usage
) -> Row:
    sends = {d: sorted(m.t for _, m in items) for d, items in _by_drone(truths.items, SimTruth).items()}
    frame_seqs = {
        d: {m.seq: (m.recv_time, a) for a, m in items}
        for d, items in _by_drone(frames.items, StateFrame).items()
    }
    pose_seqs = {
        d: {m.seq: (m.t, a) for a, m in items if m.seq is not None}
        for d, items in _by_drone(poses.items, Pose).items()
    }
    lags: list[float] = []
    state_lags: list[float] = []
    counts = [
        _count(
            sends.get(d, []), (t_start, t_end), frame_seqs.get(d, {}), pose_seqs.get(d, {}), lags, state_lags
        )
        for d in (str(i) for i in range(1, n + 1))
    ]
    lag = harness.percentiles(lags)
    state_lag = harness.percentiles(state_lags)
    tenth = max(1, n // 10)
    return {
        "drones": n,
        "frames_sent": sum(c.sent for c in counts),
        "frames_received": sum(c.poses for c in counts),
        "lag_p50_ms": lag["p50"],
        "lag_p99_ms": lag["p99"],
        "cpu": usage.cpu_percent,
        "rss_mb": usage.rss_mb,
        "frames_at_driver": sum(c.at_driver for c in counts),
        "state_frames_received": sum(c.frames for c in counts),
        "state_lag_p50_ms": state_lag["p50"],
        "state_lag_p99_ms": state_lag["p99"],
        "lag_max_ms": lag["max"],
        # The sim sends every drone's datagram in one burst per tick; the services take them in turn.
        "lag_p50_first_tenth_ms": round(float(np.nanmedian([c.lag_p50_ms for c in counts[:tenth]])), 3),
        "lag_p50_last_tenth_ms": round(float(np.nanmedian([c.lag_p50_ms for c in counts[-tenth:]])), 3),
        "seconds": round(t_end - t_start, 2),
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }


def _nearest(sends: list[float], t: float) -> int | None:
    """Index of the send time nearest `t`, if it lies within ANCHOR_S (frames are 100 ms apart)."""
    k = bisect.bisect_left(sends, t)
    best = min((j for j in (k - 1, k) if 0 <= j < len(sends)), key=lambda j: abs(sends[j] - t), default=None)
    return best if best is not None and abs(sends[best] - t) < ANCHOR_S else None


def verdict(rows: list[Row]) -> str:
    """Where the goal (0 lost frames, pose lag p99 <= 50 ms) first fails, and what the figures say about why."""
    for row in rows:
        sent, at_driver, got = row["frames_sent"], row["frames_at_driver"], row["frames_received"]
        if sent - got <= 0 and row["lag_p99_ms"] <= GOAL_LAG_P99_MS:
            continue
        cpu = row["cpu"]
        busy = [
            f"{name} {pct:.0f} %" for name, pct in cpu.items() if pct >= SATURATED_CPU and name != "bench"
        ]
        stack_cpu = sum(v for k, v in cpu.items() if k != "bench")
        why = [
            f"{sent - got} of {sent} frames lost ({sent - at_driver} before the driver, {at_driver - got} after it)"
            if sent > got
            else "0 lost",
            f"pose lag p99 {row['lag_p99_ms']} ms (StateFrame p99 {row['state_lag_p99_ms']} ms)",
        ]
        if busy:
            why.append(f"saturated: {', '.join(busy)} of one core")
        else:
            why.append(f"no process saturated (stack {stack_cpu:.0f} % of one core in all)")
        why.append(
            f"median lag grows from {row['lag_p50_first_tenth_ms']} ms (first tenth of the drones) to "
            f"{row['lag_p50_last_tenth_ms']} ms (last tenth): the sim sends all {row['drones']} datagrams in "
            "one burst per tick and driver and twin take them one by one on one thread each"
        )
        load = row.get("load_avg_1m")
        if load is not None:
            why.append(f"load average {load} on {harness.machine()['cores']} cores while measuring")
        return f"breaks at {row['drones']} drones: " + "; ".join(why)
    return f"meets the goal up to {rows[-1]['drones']} drones (0 lost, lag p99 <= {GOAL_LAG_P99_MS:.0f} ms)"


def run(counts: list[int], seconds: float, profile: bool = False, state_tap: bool = True) -> Result:
    rows: list[Row] = []
    for n in counts:
        rows.append(measure(n, seconds, state_tap=state_tap))
        report_row(rows[-1])
    result: Result = {"rows": rows, "verdict": verdict(rows), "seconds": seconds}
    plot(rows)
    broken = [r for r in rows if r["frames_sent"] > r["frames_received"] or r["lag_p99_ms"] > GOAL_LAG_P99_MS]
    if profile and broken:
        n = broken[0]["drones"]
        print(
            f"  profiling {n} drones with py-spy (a separate run, so the figures above are unprofiled)",
            flush=True,
        )
        result["profile"] = {"drones": n, **measure(n, seconds, profile=True).get("profile", {})}
    return result


def plot(rows: list[Row]) -> None:
    """bench/results/scale.png: pose lag and CPU per process against the number of drones."""
    try:
        import matplotlib
    except ImportError:
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["drones"] for r in rows]
    fig, (lag_ax, cpu_ax) = plt.subplots(1, 2, figsize=(10, 4))
    for lags, label in (
        ([r["lag_p50_ms"] for r in rows], "pose lag p50"),
        ([r["lag_p99_ms"] for r in rows], "pose lag p99"),
        ([r["state_lag_p99_ms"] for r in rows], "StateFrame lag p99"),
    ):
        lag_ax.plot(n, lags, marker="o", label=label)
    lag_ax.axhline(GOAL_LAG_P99_MS, color="grey", ls=":", label="goal p99")
    lag_ax.set_xlabel("drones (10 Hz each)")
    lag_ax.set_ylabel("ms")
    lag_ax.legend(fontsize=8)
    lag_ax.grid(True, alpha=0.3)
    for name in ("router", "sim", "driver", "twin"):
        cpu_ax.plot(n, [r["cpu"].get(name, float("nan")) for r in rows], marker="o", label=name)
    cpu_ax.set_xlabel("drones (10 Hz each)")
    cpu_ax.set_ylabel("CPU % of one core")
    cpu_ax.legend(fontsize=8)
    cpu_ax.grid(True, alpha=0.3)
    fig.suptitle("Scale: one sim, one driver, one twin")
    fig.tight_layout()
    harness.RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(harness.RESULTS / "scale.png", dpi=100)
    plt.close(fig)


def report_row(row: Row) -> None:
    cpu, rss = row["cpu"], row["rss_mb"]
    print(
        f"  {row['drones']:>3} drones: sent {row['frames_sent']}, received {row['frames_received']}, "
        f"lag p50 {row['lag_p50_ms']} p99 {row['lag_p99_ms']} ms, cpu {cpu}, rss {rss}",
        flush=True,
    )


def report(result: Result) -> None:
    rows = result["rows"]
    names = ["router", "sim", "driver", "twin"]
    table = []
    for r in rows:
        cpu, rss = r["cpu"], r["rss_mb"]
        lost = r["frames_sent"] - r["frames_received"]
        table.append(
            [
                r["drones"],
                r["frames_sent"],
                r["frames_received"],
                lost,
                r["lag_p50_ms"],
                r["lag_p99_ms"],
                *(cpu.get(k, float("nan")) for k in names),
                *(rss.get(k, float("nan")) for k in names),
            ]
        )
    harness.print_table(
        f"Scale: drones at 10 Hz, {result['seconds']} s windows",
        [
            "drones",
            "sent",
            "received",
            "lost",
            "lag p50",
            "lag p99",
            *(f"cpu% {k}" for k in names),
            *(f"MB {k}" for k in names),
        ],
        table,
    )
    print(result["verdict"])
    prof = result.get("profile")
    if prof is not None:
        for name, p in prof.items():
            if isinstance(p, int):  # "drones", the N profiled
                continue
            print(f"\n  py-spy, {prof['drones']} drones, {name} ({p['samples']} busy samples): most time in")
            for func, pct in p["self"][:6]:
                print(f"    {pct:5.1f} %  {func}")
            print("   project code on the stack:")
            for func, pct in p["project"][:6]:
                print(f"    {pct:5.1f} %  {func}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, nargs="+", default=[1, 10, 50, 100, 200])
    parser.add_argument("--seconds", type=float, default=20.0, help="measuring window per N (default 20 s)")
    parser.add_argument("--quick", action="store_true", help="8 s windows")
    parser.add_argument(
        "--profile",
        action="store_true",
        help="if the goal fails, profile the first failing N with py-spy (dev extra) in an extra run",
    )
    parser.add_argument(
        "--no-state-tap",
        action="store_true",
        help="do not subscribe to tello/*/state (less load here; no before/after-driver split)",
    )
    args = parser.parse_args(argv)
    if args.profile and harness.py_spy() is None:
        parser.error("--profile needs py-spy (pip install -e .[dev])")
    result = run(args.drones, 8.0 if args.quick else args.seconds, args.profile, not args.no_state_tap)
    report(result)
    print(f"wrote {harness.write_result('scale', dict(result))}")


if __name__ == "__main__":
    main()
