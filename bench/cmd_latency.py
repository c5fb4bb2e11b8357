"""Command latency: Zenoh put on tello/1/cmd -> the datagram's arrival at the drone, vs raw UDP, djitellopy, a bare relay.

The "drone" is a FakeDrone in this process on a private loopback address, so
the put and the arrival are timed on one clock (perf_counter). rc is
latest-wins in the driver, so puts are paced at twice the driver's pacing
interval and each datagram is timed on its own; the driver runs with its
shortest pacing interval (20 ms, not the default 100 ms; --pacing-ms) so that
1000 commands fit in 40 s. Pacing does not enter the latency while the
puts are slower than it. A third baseline, bench/zenoh_relay.py, forwards
each put as a datagram with nothing else: the floor of any Zenoh design, so
project minus relay is what the driver itself adds. A full run also runs
the driver once more with a 1 ms tick (--compare-tick-ms), to show what its
10 ms tick adds. Plot: bench/results/cmd_latency.png (CDF of every path).

    python bench/cmd_latency.py [-n 1000] [--pacing-ms 20] [--compare-tick-ms 1] [--quick]
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from bench import fakes, measurement, reporting  # noqa: E402
from bench.djitellopy_shim import local_tello  # noqa: E402
from bench.stack import Bases, Stack, open_session, private_bases, wait_alive  # noqa: E402
from common import keys  # noqa: E402
from common.addressing import nth_address  # noqa: E402
from tests.support import wait_until  # noqa: E402


def rc_text(k: int) -> str:
    """A distinct rc command for each k (never all zeros, which a driver may send itself)."""
    return f"rc {1 + k % 99} {(k // 99) % 199 - 99} {(k // (99 * 199)) % 199 - 99} 0"


def _latencies(drone: fakes.FakeDrone, sent: dict[str, int]) -> tuple[list[float], int]:
    """ms from send to arrival for every sent text that arrived; and how many never did."""
    arrived: dict[str, int] = {}
    for t, data in drone.arrivals:
        text = data.decode("ascii", "replace").strip()
        if text in sent and text not in arrived:
            arrived[text] = t
    lat = [(arrived[s] - t0) / 1e6 for s, t0 in sent.items() if s in arrived]
    return lat, len(sent) - len(lat)


def _settle(drone: fakes.FakeDrone, sent: dict[str, int], timeout: float = 2.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = {d.decode("ascii", "replace").strip() for _, d in drone.arrivals}
        if all(s in got for s in sent):
            return
        time.sleep(0.05)


def measure_project(
    drone: fakes.FakeDrone,
    bases: Bases,
    n: int,
    pacing_ms: float,
    start_k: int,
    tick_ms: float | None = None,
) -> tuple[list[float], int]:
    config: dict[str, dict[str, object]] | None = None
    if tick_ms is not None:
        config = {"driver": {"tick_s": tick_ms / 1000.0}}
    with Stack("cmd_latency", bases=bases, config=config) as stack:
        endpoint = stack.router()
        stack.start_service("driver", "--pacing", str(pacing_ms / 1000.0))
        with open_session(endpoint) as session:
            token = session.liveliness().declare_token(keys.alive_control("1", "bench"))
            drone.wait_for_command()
            drone.streaming.set()
            wait_alive(session, ["1"], "driver")
            session.put(keys.cmd("1"), "takeoff")
            time.sleep(1.0)
            sent = _paced(lambda text: session.put(keys.cmd("1"), text), start_k, n, 2.0 * pacing_ms / 1000.0)
            _settle(drone, sent)
            stack.check_alive()
            token.undeclare()
    return _latencies(drone, sent)


def measure_relay(
    drone: fakes.FakeDrone, local_ip: str, n: int, interval: float, start_k: int
) -> tuple[list[float], int]:
    """The same puts through bench/zenoh_relay.py: router hop and one Python callback, no validation or pacing."""
    with Stack("cmd_relay") as stack:
        endpoint = stack.router()
        stack.start_relay(
            "relay",
            "--key",
            keys.cmd("1"),
            "--bind",
            local_ip,
            "--to",
            f"{drone.ip}:8889",
        )
        with open_session(endpoint) as session:
            wait_until(lambda: _relay_ready(session, drone), 15.0, interval=0.2, what="the relay")
            sent = _paced(lambda text: session.put(keys.cmd("1"), text), start_k, n, interval)
            _settle(drone, sent)
            stack.check_alive()
    return _latencies(drone, sent)


def _paced(send: Callable[[str], object], start_k: int, n: int, interval: float) -> dict[str, int]:
    """Send n distinct rc commands with `send`, one per `interval`; their send times (perf_counter ns)."""
    sent: dict[str, int] = {}
    next_t = time.perf_counter()
    for k in range(start_k, start_k + n):
        next_t += interval
        while (delay := next_t - time.perf_counter()) > 0:
            time.sleep(delay)
        text = rc_text(k)
        sent[text] = time.perf_counter_ns()
        send(text)
    return sent


def _relay_ready(session: zenoh.Session, drone: fakes.FakeDrone) -> bool:
    """Probe with a datagram the relay must forward."""
    before = len(drone.arrivals)
    session.put(keys.cmd("1"), "relay-probe")
    time.sleep(0.1)
    return any(d == b"relay-probe" for _, d in drone.arrivals[before:])


def measure_raw(
    drone: fakes.FakeDrone, local_ip: str, n: int, interval: float, start_k: int
) -> tuple[list[float], int]:
    """What djitellopy does underneath: sendto() of the SDK text from a plain UDP socket."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((local_ip, 0))
        sent = _paced(lambda text: sock.sendto(text.encode(), (drone.ip, 8889)), start_k, n, interval)
    _settle(drone, sent)
    return _latencies(drone, sent)


def measure_djitellopy(
    drone: fakes.FakeDrone, local_ip: str, n: int, interval: float, start_k: int
) -> tuple[list[float], int]:
    """djitellopy's send_rc_control, its wildcard binds redirected to a private address (never 0.0.0.0:8889)."""
    tello = local_tello(drone.ip, local_ip)

    def send(text: str) -> None:
        a, b, c, d = (int(v) for v in text.split()[1:])
        tello.send_rc_control(a, b, c, d)

    sent = _paced(send, start_k, n, interval)
    _settle(drone, sent)
    return _latencies(drone, sent)


def run(
    n: int = 1000,
    pacing_ms: float = 20.0,
    djitellopy: bool = True,
    baseline_n: int | None = None,
    tick_ms: float | None = None,
    compare_tick_ms: float | None = None,
    plot: bool = True,
) -> dict[str, object]:
    """Every path over the same fake drone; with `compare_tick_ms`, the driver once more with that tick."""
    bases = private_bases()
    interval = 2.0 * pacing_ms / 1000.0
    nb = baseline_n or n
    with fakes.bench_drone(bases.sim) as drone:
        project, project_lost = measure_project(drone, bases, n, pacing_ms, 0, tick_ms)
        relay, relay_lost = measure_relay(drone, nth_address(bases.driver, 22), nb, interval, n + 2 * nb)
        raw, raw_lost = measure_raw(drone, nth_address(bases.driver, 20), nb, interval, n)
        dji, dji_lost = (
            measure_djitellopy(drone, nth_address(bases.driver, 21), nb, interval, n + nb)
            if djitellopy
            else ([], 0)
        )
        fast: list[float] = []
        if compare_tick_ms is not None:
            fast, _ = measure_project(drone, bases, nb, pacing_ms, n + 3 * nb, compare_tick_ms)
    p, r, z = measurement.percentiles(project), measurement.percentiles(raw), measurement.percentiles(relay)
    result: dict[str, object] = {
        "n": n,
        "baseline_n": nb,
        "project_ms": p,
        "raw_ms": r,
        "added_p50_ms": round(p["p50"] - r["p50"], 3),
        "added_p99_ms": round(p["p99"] - r["p99"], 3),
        "ratio_p50": round(p["p50"] / r["p50"], 1) if r["p50"] else None,
        "ratio_p99": round(p["p99"] / r["p99"], 1) if r["p99"] else None,
        "zenoh_relay_ms": z,
        "added_over_relay_p50_ms": round(p["p50"] - z["p50"], 3),
        "added_over_relay_p99_ms": round(p["p99"] - z["p99"], 3),
        "lost": {"project": project_lost, "raw": raw_lost, "djitellopy": dji_lost, "zenoh_relay": relay_lost},
        "pacing_ms": pacing_ms,
        "driver_tick_ms": tick_ms,
        "put_interval_ms": interval * 1000.0,
    }
    if djitellopy:
        result["djitellopy_ms"] = measurement.percentiles(dji)
    if compare_tick_ms is not None:
        result["project_fast_tick_ms"] = measurement.percentiles(fast)
        result["fast_tick_ms"] = compare_tick_ms
    if plot:
        reporting.plot_cdf(
            "cmd_latency",
            {
                "project (driver)": project,
                **({f"project, driver tick {compare_tick_ms:g} ms": fast} if fast else {}),
                "bare Zenoh relay": relay,
                "djitellopy": dji,
                "raw UDP": raw,
            },
            "Command latency: put / send -> datagram at the drone",
        )
    return result


def report(result: dict[str, object]) -> None:
    rows = [
        [name, *(result[key][q] for q in ("p50", "p90", "p99", "max"))]  # type: ignore[index]
        for name, key in (
            ("project (put -> driver -> datagram)", "project_ms"),
            ("minimal Zenoh relay (put -> datagram)", "zenoh_relay_ms"),
            ("raw UDP socket", "raw_ms"),
            ("djitellopy", "djitellopy_ms"),
            (f"project, driver tick {result.get('fast_tick_ms')} ms", "project_fast_tick_ms"),
        )
        if key in result
    ]
    reporting.print_table(
        f"Command latency, {result['n']} rc commands (ms)", ["path", "p50", "p90", "p99", "max"], rows
    )
    print(
        f"added by the project: p50 {result['added_p50_ms']} ms, p99 {result['added_p99_ms']} ms "
        f"(ratio p50 x{result['ratio_p50']}, p99 x{result['ratio_p99']}); over the minimal relay: "
        f"p50 {result['added_over_relay_p50_ms']} ms, p99 {result['added_over_relay_p99_ms']} ms; lost {result['lost']}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=1000, help="rc commands per path (default 1000)")
    parser.add_argument(
        "--pacing-ms",
        type=float,
        default=20.0,
        help="driver pacing interval (default 20, the driver's minimum); puts go at twice it",
    )
    parser.add_argument(
        "--tick-ms", type=float, help="driver's tick_s in ms (default: the driver's own, 10 ms)"
    )
    parser.add_argument(
        "--compare-tick-ms",
        type=float,
        metavar="MS",
        help="also run the driver with tick_s = MS ms (default in a full run: 1; none with --quick)",
    )
    parser.add_argument("--no-djitellopy", action="store_true")
    parser.add_argument(
        "--quick", action="store_true", help="1000 project commands, 300 per baseline (about 65 s)"
    )
    args = parser.parse_args(argv)
    compare = args.compare_tick_ms if args.compare_tick_ms is not None else (None if args.quick else 1.0)
    result = run(
        args.n, args.pacing_ms, not args.no_djitellopy, 300 if args.quick else None, args.tick_ms, compare
    )
    report(result)
    print(f"wrote {reporting.write_result('cmd_latency', result)}")


if __name__ == "__main__":
    main()
