"""State-to-pose latency: a state datagram's send time at the drone -> driver StateFrame publish -> twin Pose publish.

The drone is a FakeDrone in this process that streams hovering state at
10 Hz and stamps each datagram with a counter in its `time` field, so every
StateFrame names the datagram behind it; the twin's Pose carries the
StateFrame's seq. Send and arrival times are read in this process
(time.time()), so no clock sync is involved; the driver's own receive time
(StateFrame.recv_time) splits the path into UDP + driver and Zenoh + twin.
After the window, a second fake drone streams for as long again through
two bare relays (bench/zenoh_relay.py) where the driver and the twin stand:
the same UDP datagram, router hops and Python callbacks, none of the
services' work. That is the path's floor on this machine in these minutes.
With --baseline REF (default main) the same run follows on REF's code
(bench/baseline.py), under the same load; the load average is recorded.

    python bench/state_latency.py [--seconds 60] [--quick] [--baseline main]
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from bench import baseline, fakes, measurement, reporting  # noqa: E402
from bench.stack import Stack, open_session, private_bases, wait_alive  # noqa: E402
from common import keys  # noqa: E402
from common.addressing import nth_address  # noqa: E402
from common.models import Pose, StateFrame  # noqa: E402
from common.sdk import parse_state_text  # noqa: E402
from tests.support import wait_until  # noqa: E402


class Arrivals:
    """Payloads with their arrival time; decoded only after the measurement."""

    def __init__(self) -> None:
        self.items: list[tuple[float, bytes]] = []
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        now = time.time()
        data = sample.payload.to_bytes()
        with self._lock:
            self.items.append((now, data))

    def snapshot(self) -> list[tuple[float, bytes]]:
        with self._lock:
            return list(self.items)


GOAL_P99_MS = 2.0
FLOOR_STATE, FLOOR_POSE = "bench/floor/1/state", "bench/floor/1/pose"


def counted_window(drone: fakes.FakeDrone, seconds: float) -> dict[int, float]:
    """The send times of the frames a streaming `drone` sends in `seconds`, by counter.

    The window opens 1 s in, so that the path has seen its first frames (the
    driver its link, the twin its first pose) before counting, and the last
    frame gets 0.5 s to arrive after it closes.
    """
    time.sleep(1.0)
    first = max(drone.state_sent, default=0)
    time.sleep(seconds)
    last = max(drone.state_sent)
    time.sleep(0.5)
    sent = dict(drone.state_sent)  # one copy in C: the drone's thread still adds to it
    return {c: t for c, t in sent.items() if first < c <= last}


def measure_floor(
    stack: Stack, session: zenoh.Session, drone_ip: str, relay_ip: str, seconds: float
) -> list[float]:
    """ms from each datagram's send to its arrival here through the two bare relays."""
    arrivals = Arrivals()
    with fakes.bench_drone(drone_ip, driver_ip=relay_ip) as drone:
        stack.start_relay(
            "relay-udp",
            "--listen",
            f"{relay_ip}:{drone.state_port}",
            "--put-key",
            FLOOR_STATE,
        )
        stack.start_relay("relay-hop", "--key", FLOOR_STATE, "--put-key", FLOOR_POSE)
        # the state too, as the services' run takes both: the router's work is the same
        subs = [
            session.declare_subscriber(FLOOR_STATE, Arrivals()),
            session.declare_subscriber(FLOOR_POSE, arrivals),
        ]
        try:
            wait_until(
                lambda: bool(arrivals.snapshot()), 15.0, interval=0.1, what="a frame through the relays"
            )
            sent = counted_window(drone, seconds)
        finally:
            for sub in subs:
                sub.undeclare()
    out = []
    for arrival, data in arrivals.snapshot():
        counter = int(parse_state_text(data)["time"])
        if counter in sent:
            out.append((arrival - sent[counter]) * 1000.0)
    return out


def run(seconds: float = 60.0, tree: Path | None = None, name: str = "state_latency") -> dict[str, object]:
    """One run against driver and twin of `tree`'s code (None: this tree); the CDF plot is `name`.png."""
    bases = private_bases()
    env = baseline.code_env(tree)
    with fakes.bench_drone(bases.sim) as drone, Stack("state_latency", bases=bases) as stack:
        endpoint = stack.router()
        stack.start_service("driver", env=env)
        stack.start_service("twin", env=env)
        with open_session(endpoint) as session:
            frames, poses = Arrivals(), Arrivals()
            subs = [
                session.declare_subscriber(keys.state("1"), frames),
                session.declare_subscriber(keys.twin_pose("1"), poses),
            ]
            drone.wait_for_command()
            wait_alive(session, ["1"], "twin")
            drone.streaming.set()
            sent = counted_window(drone, seconds)
            stack.check_alive()
            for sub in subs:
                sub.undeclare()
            drone.streaming.clear()  # the floor runs alone, as the services did
            floor = measure_floor(
                stack, session, nth_address(bases.sim, 1), nth_address(bases.driver, 40), seconds
            )
    by_seq: dict[int, tuple[int, float, float]] = {}  # seq -> (counter, driver recv_time, frame arrival here)
    for arrival, frame in measurement.decode_all(frames.snapshot(), StateFrame):
        by_seq[frame.seq] = (frame.time, frame.recv_time, arrival)
    to_pose, to_frame, to_driver = [], [], []
    for arrival, pose in measurement.decode_all(poses.snapshot(), Pose):
        seq = pose.seq
        if seq not in by_seq:
            continue
        counter, recv_time, frame_arrival = by_seq[seq]
        if counter not in sent:
            continue
        t0 = sent[counter]
        to_pose.append((arrival - t0) * 1000.0)
        to_frame.append((frame_arrival - t0) * 1000.0)
        to_driver.append((recv_time - t0) * 1000.0)
    pose_ms, frame_ms, driver_ms, floor_ms = (
        measurement.percentiles(v) for v in (to_pose, to_frame, to_driver, floor)
    )
    reporting.plot_cdf(
        name,
        {
            "-> driver receive": to_driver,
            "-> StateFrame on Zenoh": to_frame,
            "-> twin Pose on Zenoh": to_pose,
            "-> two bare relays (the floor)": floor,
        },
        "State latency: datagram sent at the drone -> ...",
    )
    return {
        "n": len(to_pose),
        "p50_ms": pose_ms["p50"],
        "p99_ms": pose_ms["p99"],
        "sent": len(sent),
        "pose_ms": pose_ms,
        "state_frame_ms": frame_ms,
        "driver_receive_ms": driver_ms,
        "floor_ms": floor_ms,
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }


def report(result: dict[str, object]) -> None:
    runs = baseline.runs(result)
    rows = [
        [
            f"{label}, {code}",
            *(reporting.figures(r[key])[q] for q in ("p50", "p90", "p99", "max")),
            r["load_avg_1m"],
        ]
        for label, key in (
            ("datagram -> driver receive", "driver_receive_ms"),
            ("datagram -> StateFrame on Zenoh", "state_frame_ms"),
            ("datagram -> twin Pose on Zenoh", "pose_ms"),
            ("datagram -> two bare relays (floor)", "floor_ms"),
        )
        for code, r in runs.items()
        if key in r
    ]
    reporting.print_table(
        f"State-to-pose latency, {result['n']} of {result['sent']} frames (ms)",
        ["stage", "p50", "p90", "p99", "max", "load 1m"],
        rows,
    )
    p99 = reporting.figures(result["pose_ms"])["p99"]
    floor = reporting.figures(result["floor_ms"])
    print(
        f"  datagram -> pose p99 {p99} ms (goal <= {GOAL_P99_MS:g}: {'met' if p99 <= GOAL_P99_MS else 'NOT met'}); "
        f"through two bare relays p50 {floor['p50']} ms, p99 {floor['p99']} ms"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="measuring time at 10 Hz (default 60 s)")
    parser.add_argument("--quick", action="store_true", help="15 s")
    baseline.add_flag(parser)
    args = parser.parse_args(argv)
    seconds = 15.0 if args.quick else args.seconds
    result = run(seconds)
    baseline.measure_too(result, args.baseline, lambda tree: run(seconds, tree, "state_latency_baseline"))
    report(result)
    print(f"wrote {reporting.write_result('state_latency', result)}")


if __name__ == "__main__":
    main()
