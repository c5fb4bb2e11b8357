"""Scale: N simulated drones at 10 Hz through sim, driver and twin (one or several processes each).

For each N a fresh stack (router; `tello-sim`, `tello-driver` and
`tello-twin`, each as --procs processes serving a slice of the ids with
`--ids A-B`) runs on private addresses. Over a measuring window this
process counts, per drone, the frames the sim sent (its truth messages,
published right after each datagram with t = send time) and the Poses the
twin published (and, with --state-tap, the driver's StateFrames). Frames are
counted per drone between two anchors inside the window: frames the driver
received within 20 ms of a send (sim truth t), so surely that send's. The
driver numbers every frame it receives (StateFrame.seq, carried by the
Pose) and loopback UDP keeps order, so between anchors seq n + j is send
k + j: fewer poses than sends is a lost frame. A pose's lag is its arrival
here minus its send's t. Callbacks only store bytes; decoding waits until
the window is over.

CPU per drone-frame is the CPU time of sim, driver, twin and router over the
window divided by the frames sent in it; memory per drone is their resident
memory divided by N. With --baseline REF (default main) the same
measurement runs on REF's code (bench/baseline.py) in the same session,
for the N given by --baseline-drones, with one process per service as
REF has, and the table shows both and their ratio. The bench's own taps
load the router as well (every truth and pose goes to this process too),
equally in both.

    python bench/scale.py [--drones 200 500 1000] [--procs 1 2] [--seconds 10] [--baseline main]
"""

from __future__ import annotations

import argparse
import bisect
import os
import signal
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from bench import baseline, measurement, reporting  # noqa: E402
from bench.stack import Stack, open_session, wait_alive  # noqa: E402
from common import keys  # noqa: E402
from common.models import Pose, SimTruth, StateFrame  # noqa: E402
from common.session import declare_keyexprs  # noqa: E402
from tests.support import wait_until  # noqa: E402

GOAL_LAG_P99_MS = 100.0
GOAL_US_PER_FRAME = 150.0
ANCHOR_S = 0.02  # a frame received this close to a send is surely that send's (frames are 100 ms apart)
STATE_HZ = 10.0
STACK = ("router", "sim", "driver", "twin")


class Tap:
    """(arrival, payload) of every sample, kept only while `on` is set; before that, the drones heard."""

    def __init__(self) -> None:
        self.items: list[tuple[float, bytes]] = []
        self.on = False
        self.heard: set[str] = set()
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        if not self.on:
            self.heard.add(keys.parse(str(sample.key_expr)).drone_id)
            return
        item = (time.time(), sample.payload.to_bytes())
        with self._lock:
            self.items.append(item)


@dataclass
class Row:
    """One stack at one fleet size: what was sent, what arrived and how late, and what it cost."""

    drones: int
    procs: int
    code: str  # "this tree" or the baseline ref
    seconds: float
    frames_sent: int
    frames_received: int
    lag_p50_ms: float
    lag_p99_ms: float
    lag_max_ms: float
    cpu: dict[str, float]  # % of one core per service (its processes summed), and "bench"
    rss_mb: dict[str, float]  # peak resident MB per service (its processes summed)
    us_per_drone_frame: float  # CPU of sim + driver + twin + router per frame sent
    kb_per_drone: float  # resident memory of sim + driver + twin + router per drone
    load_avg_1m: float
    frames_at_driver: int = 0
    state_frames_received: int = 0
    state_lag_p99_ms: float = float("nan")
    truths_missing: int = 0  # DroneCount.truths_missing summed: then `lost` is not known
    # Per service, its CPU % by kind of thread: Python's ("python") and Zenoh's pools (rx, tx, net, ...)
    cpu_threads: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def lost(self) -> int:
        return self.frames_sent - self.frames_received


@dataclass
class Frames:
    """The decoded taps of one window: per drone, send times and the frames and poses by seq."""

    sends: dict[str, list[float]] = field(default_factory=dict)
    frames: dict[str, dict[int, tuple[float, float]]] = field(default_factory=dict)  # seq -> (recv, here)
    poses: dict[str, dict[int, tuple[float, float]]] = field(default_factory=dict)


def measure(
    n: int,
    seconds: float,
    procs: int,
    tree: Path | None = None,
    code: str = "this tree",
    state_tap: bool = False,
    profiles: list[measurement.Profile] | None = None,
) -> Row:
    """One fresh stack of `n` drones, `procs` processes per service, running `tree`'s code (None: this
    tree); with `profiles`, py-spy samples sim, driver and twin over the window into it."""
    env = baseline.code_env(tree)
    all_ids = [str(i) for i in range(1, n + 1)]
    with Stack(f"scale{n}", all_ids) as stack:
        endpoint = stack.router()
        for name in ("sim", "driver", "twin"):
            stack.start_sliced(name, procs, env)
        with open_session(endpoint) as session:
            truths, frames, poses = Tap(), Tap(), Tap()
            tapped = (keys.sim_truth, keys.twin_pose, *((keys.state,) if state_tap else ()))
            known = declare_keyexprs(session, (k(i) for i in all_ids for k in tapped))
            subs = [
                session.declare_subscriber(keys.sim_truth(keys.ANY), truths),
                session.declare_subscriber(keys.twin_pose(keys.ANY), poses),
            ]
            if state_tap:
                subs.append(session.declare_subscriber(keys.state(keys.ANY), frames))
            wait_alive(session, all_ids, "driver", timeout=90.0)
            wait_alive(session, all_ids, "twin", timeout=90.0)
            # Every drone's link up and its poses through (a driver says `command` to one drone after
            # another) before counting.
            wait_until(lambda: len(poses.heard) == n, 120.0, interval=0.5, what=f"poses of all {n} drones")
            time.sleep(2.0)
            pids = {**stack.pids(), "bench": os.getpid()}
            with measurement.ProcSampler(pids) as sampler:
                for tap in (truths, frames, poses):
                    tap.on = True
                t_start = time.time()
                if profiles is not None:
                    # The router's work is all in Rust threads, which py-spy (Python frames) does not see.
                    targets = {k: v for k, v in pids.items() if k.split(".")[0] in ("sim", "driver", "twin")}
                    profiles += measurement.profile(targets, seconds, reporting.RESULTS / f"scale{n}")
                time.sleep(max(0.0, t_start + seconds - time.time()))
                t_end = time.time()
                time.sleep(0.5)  # the frames sent just before t_end are still on their way
                for tap in (truths, frames, poses):
                    tap.on = False
            usage = sampler.usage()
            stack.check_alive()
            for sub in subs:
                sub.undeclare()
            for k in known:
                session.undeclare(k)
    return _row(n, procs, code, _decode(truths, frames, poses), t_start, t_end, usage)


def _decode(truths: Tap, frames: Tap, poses: Tap) -> Frames:
    out = Frames()
    sends: dict[str, list[float]] = defaultdict(list)
    for _, truth in measurement.decode_all(truths.items, SimTruth):
        assert isinstance(truth, SimTruth)
        sends[truth.id].append(truth.t)
    out.sends = {d: sorted(t) for d, t in sends.items()}
    by_seq: dict[str, dict[int, tuple[float, float]]] = defaultdict(dict)
    for arrival, frame in measurement.decode_all(frames.items, StateFrame):
        assert isinstance(frame, StateFrame)
        by_seq[frame.id][frame.seq] = (frame.recv_time, arrival)
    out.frames = dict(by_seq)
    pose_seq: dict[str, dict[int, tuple[float, float]]] = defaultdict(dict)
    for arrival, pose in measurement.decode_all(poses.items, Pose):
        assert isinstance(pose, Pose)
        if pose.seq is not None:
            pose_seq[pose.id][pose.seq] = (pose.t, arrival)
    out.poses = dict(pose_seq)
    return out


@dataclass
class DroneCount:
    sent: int = 0  # datagrams the sim sent between the first and last frame counted
    at_driver: int = 0  # of them, received by the driver (its seq numbers the frames it received)
    frames: int = 0  # StateFrames that reached this process
    poses: int = 0  # Poses that reached this process
    # Frames the driver numbered beyond the sends counted between the anchors: the sends' truths were
    # dropped (the sim's truth publisher drops rather than stall its loop), so `sent` is short by this.
    truths_missing: int = 0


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
    count.truths_missing = max(0, count.at_driver - count.sent)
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
            lags.append((poses[seq][1] - sends[k]) * 1000.0)
    return count


def _by_service(values: dict[str, float]) -> dict[str, float]:
    """`sim.1` + `sim.2` -> `sim`: a service's processes summed."""
    out: dict[str, float] = defaultdict(float)
    for name, v in values.items():
        out[name.split(".")[0]] += v
    return {k: round(v, 1) for k, v in out.items()}


def _threads_by_service(threads: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """`sim.1` + `sim.2` -> `sim`, kind by kind."""
    out: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for name, kinds in threads.items():
        for kind, v in kinds.items():
            out[name.split(".")[0]][kind] += v
    return {k: {kind: round(v, 1) for kind, v in kinds.items()} for k, kinds in out.items()}


def _row(
    n: int, procs: int, code: str, got: Frames, t_start: float, t_end: float, usage: measurement.Usage
) -> Row:
    lags: list[float] = []
    state_lags: list[float] = []
    counts = [
        _count(
            got.sends.get(d, []),
            (t_start, t_end),
            got.frames.get(d, {}),
            got.poses.get(d, {}),
            lags,
            state_lags,
        )
        for d in (str(i) for i in range(1, n + 1))
    ]
    lag = measurement.percentiles(lags)
    cpu, rss = _by_service(usage.cpu_percent), _by_service(usage.rss_mb)
    window = t_end - t_start
    sent_in_window = sum(1 for d in got.sends.values() for t in d if t_start <= t < t_end)
    stack_cores = sum(cpu.get(k, 0.0) for k in STACK) / 100.0
    return Row(
        drones=n,
        procs=procs,
        code=code,
        seconds=round(window, 2),
        frames_sent=sum(c.sent for c in counts),
        frames_received=sum(c.poses for c in counts),
        lag_p50_ms=lag["p50"],
        lag_p99_ms=lag["p99"],
        lag_max_ms=lag["max"],
        cpu=cpu,
        rss_mb=rss,
        us_per_drone_frame=round(stack_cores * window * 1e6 / max(sent_in_window, 1), 1),
        kb_per_drone=round(sum(rss.get(k, 0.0) for k in STACK) * 1024.0 / n, 1),
        load_avg_1m=round(os.getloadavg()[0], 2),
        frames_at_driver=sum(c.at_driver for c in counts),
        state_frames_received=sum(c.frames for c in counts),
        state_lag_p99_ms=measurement.percentiles(state_lags)["p99"],
        truths_missing=sum(c.truths_missing for c in counts),
        cpu_threads=_threads_by_service(usage.threads),
    )


def _nearest(sends: list[float], t: float) -> int | None:
    """Index of the send time nearest `t`, if it lies within ANCHOR_S (frames are 100 ms apart)."""
    k = bisect.bisect_left(sends, t)
    best = min((j for j in (k - 1, k) if 0 <= j < len(sends)), key=lambda j: abs(sends[j] - t), default=None)
    return best if best is not None and abs(sends[best] - t) < ANCHOR_S else None


def verdict(rows: Sequence[Row]) -> list[str]:
    """Each goal of issue 20 that scale.py measures, with its figure: met or not."""
    ours = [r for r in rows if r.code == "this tree"]
    out = []
    for r in ours:
        rate = (r.frames_sent + r.truths_missing) / max(
            r.drones * r.seconds, 1e-9
        )  # what surely left the sim
        on_time = rate >= 0.95 * STATE_HZ and r.truths_missing == 0
        ok = on_time and r.lost <= 0 and r.lag_p99_ms <= GOAL_LAG_P99_MS
        lost = (
            f"{r.lost} of {r.frames_sent} frames lost"
            if r.truths_missing == 0
            else f"loss not known ({r.truths_missing} frames at the driver had no truth: the sim dropped them)"
        )
        out.append(
            f"{r.drones} drones, {r.procs} process(es) each: the sim sent {rate:.1f} of {STATE_HZ:g} frames a second "
            f"a drone; {lost}, pose lag "
            f"p99 {r.lag_p99_ms} ms (goal 0 lost, <= {GOAL_LAG_P99_MS:.0f} ms: {'met' if ok else 'NOT met'}); "
            f"{r.us_per_drone_frame} us CPU per drone-frame (goal <= {GOAL_US_PER_FRAME:.0f}: "
            f"{'met' if r.us_per_drone_frame <= GOAL_US_PER_FRAME else 'NOT met'}); {r.kb_per_drone} kB per drone; "
            f"load average {r.load_avg_1m} on {reporting.machine()['cores']} cores"
        )
    for b in (r for r in rows if r.code != "this tree"):
        for mine in (r for r in ours if r.drones == b.drones):
            out.append(
                f"{b.drones} drones, this tree with {mine.procs} process(es) each against {b.code} with "
                f"{b.procs}: CPU per drone-frame "
                f"{mine.us_per_drone_frame} vs {b.us_per_drone_frame} us "
                f"({b.us_per_drone_frame / max(mine.us_per_drone_frame, 1e-9):.2f}x cheaper), memory per drone "
                f"{mine.kb_per_drone} vs {b.kb_per_drone} kB, pose lag p99 {mine.lag_p99_ms} vs {b.lag_p99_ms} ms, "
                f"lost {mine.lost} vs {b.lost}"
            )
    return out


def plot(rows: Sequence[Row]) -> Path | None:
    """bench/results/scale.png: pose lag p99, CPU per drone-frame and memory per drone against N."""
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for code, procs in dict.fromkeys((r.code, r.procs) for r in rows):
        mine = sorted((r for r in rows if (r.code, r.procs) == (code, procs)), key=lambda r: r.drones)
        n = [r.drones for r in mine]
        label = f"{code} ({procs} proc/service)"
        marker = "o" if code == "this tree" else "s"
        axes[0].plot(n, [r.lag_p99_ms for r in mine], marker=marker, label=label)
        axes[1].plot(n, [r.us_per_drone_frame for r in mine], marker=marker, label=label)
        axes[2].plot(n, [r.kb_per_drone for r in mine], marker=marker, label=label)
    axes[0].axhline(GOAL_LAG_P99_MS, color="grey", ls=":", label="goal")
    axes[1].axhline(GOAL_US_PER_FRAME, color="grey", ls=":", label="goal")
    axes[1].set_yscale("log")  # an overloaded stack that sends few frames costs orders of magnitude more each
    for ax, ylabel in zip(
        axes, ("pose lag p99, ms", "CPU per drone-frame, us (sim+driver+twin+router)", "kB per drone")
    ):
        ax.set_xlabel("drones (10 Hz each)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Scale: drones at 10 Hz on a 2-core machine")
    fig.tight_layout()
    reporting.RESULTS.mkdir(parents=True, exist_ok=True)
    out = reporting.RESULTS / "scale.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def report(rows: Sequence[Row], lines: Sequence[str]) -> None:
    table = [
        [
            r.code,
            r.drones,
            r.procs,
            r.frames_sent,
            r.lost,
            r.truths_missing,
            r.lag_p50_ms,
            r.lag_p99_ms,
            r.us_per_drone_frame,
            r.kb_per_drone,
            *(r.cpu.get(k, float("nan")) for k in STACK),
            r.cpu.get("bench", float("nan")),
            r.load_avg_1m,
        ]
        for r in rows
    ]
    reporting.print_table(
        "Scale: drones at 10 Hz (CPU % of one core per service, its processes summed)",
        [
            "code",
            "drones",
            "procs",
            "sent",
            "lost",
            "no truth",
            "lag p50",
            "lag p99",
            "us/frame",
            "kB/drone",
            *(f"cpu% {k}" for k in STACK),
            "cpu% bench",
            "load 1m",
        ],
        table,
    )
    for line in lines:
        print(f"  {line}")


def run(
    counts: Sequence[int],
    seconds: float,
    procs: Sequence[int],
    baseline_ref: str | None,
    baseline_counts: Sequence[int],
    state_tap: bool,
) -> list[Row]:
    rows: list[Row] = []
    for k in procs:
        for n in counts:
            rows.append(measure(n, seconds, min(k, n), state_tap=state_tap))
            _progress(rows[-1])
    if baseline_ref is not None:
        with baseline.checkout(baseline_ref) as tree:
            code = f"{baseline_ref} {baseline.revision(baseline_ref)}"
            for n in baseline_counts:
                rows.append(measure(n, seconds, 1, tree, code, state_tap))
                _progress(rows[-1])
    return rows


def _progress(r: Row) -> None:
    print(
        f"  {r.code}, {r.drones} drones x {r.procs}: lost {r.lost} of {r.frames_sent}, lag p99 {r.lag_p99_ms} ms, "
        f"{r.us_per_drone_frame} us/frame, cpu {r.cpu}",
        flush=True,
    )
    print(f"    by thread: {reporting.threads_line(r.cpu_threads, STACK)}", flush=True)


def _on_alarm(signum: int, frame: object) -> None:
    raise TimeoutError("bench/scale.py ran out of its --timeout")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--drones", type=int, nargs="+", default=[200, 500, 1000])
    parser.add_argument(
        "--procs",
        type=int,
        nargs="+",
        default=[2],
        help="processes per service, each value a series (default 2, one per core)",
    )
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring window per N (default 10 s)")
    parser.add_argument("--quick", action="store_true", help="5 s windows, the smallest fleet only")
    baseline.add_flag(parser)
    parser.add_argument(
        "--baseline-drones",
        type=int,
        nargs="+",
        default=[200],
        metavar="N",
        help="fleet sizes for the baseline",
    )
    parser.add_argument(
        "--state-tap", action="store_true", help="also tap tello/*/state (split before/after driver)"
    )
    parser.add_argument(
        "--profile", action="store_true", help="profile the largest N with py-spy (dev extra) in an extra run"
    )
    parser.add_argument(
        "--timeout", type=float, default=20.0, metavar="MIN", help="give up after MIN minutes"
    )
    args = parser.parse_args(argv)
    signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(int(args.timeout * 60))
    ref = None if args.baseline == "none" else args.baseline
    seconds = 5.0 if args.quick else args.seconds
    counts = [min(args.drones)] if args.quick else args.drones
    rows = run(counts, seconds, args.procs, ref, args.baseline_drones, args.state_tap)
    profiles: list[measurement.Profile] = []
    if args.profile and measurement.py_spy() is not None:
        n = max(counts)
        print(f"  profiling {n} drones with py-spy (an extra run, so the figures above are unprofiled)")
        measure(n, seconds, min(max(args.procs), n), profiles=profiles)
    signal.alarm(0)
    lines = verdict(rows)
    plot(rows)
    report(rows, lines)
    for prof in profiles:
        print(f"\n  py-spy, {prof.process} ({prof.samples} busy samples): most time in")
        for func, pct in prof.self_top[:6]:
            print(f"    {pct:5.1f} %  {func}")
    result: dict[str, object] = {
        "rows": [asdict(r) for r in rows],
        "verdict": lines,
        "profile": {
            p.process: {"samples": p.samples, "self": p.self_top, "project": p.total_top} for p in profiles
        },
    }
    print(f"wrote {reporting.write_result('scale', result)}")


if __name__ == "__main__":
    main()
