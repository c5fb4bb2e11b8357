"""Client API latency: an answered read (battery()) and a move's return, through tello_twin and djitellopy, on one sim.

One run, one simulator serving three drones on private loopback addresses:
drone 1 flown through the project (router, driver, tello_twin.Drone), drone
2 flown directly by djitellopy 2.5 over UDP (its wildcard binds redirected to
a private address, never 0.0.0.0), and drone 3 read through
bench/zenoh_relay.py, the floor: the same two router hops and the drone's
round trip as drone 1's reads, with one bare Python callback at each end
where the driver and the API stand. The project's reads and the relay's
alternate in blocks, so that both see the same minutes of the machine.
Reads are spaced at twice the driver's
pacing interval (run at 20 ms, its minimum) so that pacing never enters the
figure. A move's return is measured from the moment its `ok` reached the
driver (the `answered` event's time, stamped by the driver on receipt) to
the moment Drone.forward() returned; for djitellopy, from the `ok`'s
arrival on its socket to the return of move_forward().

    python bench/client_latency.py [-n 300] [--moves 20] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import cast

import zenoh

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import measurement, reporting  # noqa: E402
from bench.djitellopy_shim import local_tello  # noqa: E402
from bench.stack import Stack, open_session, private_bases, wait_alive  # noqa: E402
from common.addressing import drone_address, nth_address  # noqa: E402
from tello_twin import Connection, Drone  # noqa: E402
from tests.support import wait_until  # noqa: E402

PACING_MS = 20.0
MOVE_CM = 20
BLOCKS = 10  # the project's and the relay's reads alternate in this many blocks each
RELAY_DRONE = 3
RELAY_CMD, RELAY_REPLY = "bench/relay/3/cmd", "bench/relay/3/reply"


class RelayReads:
    """SDK text through bench/zenoh_relay.py and back: a put, and the reply's sample in a callback."""

    def __init__(self, session: zenoh.Session):
        self._answered = threading.Event()
        self._reply = b""
        self._pub = session.declare_publisher(RELAY_CMD)
        self._sub = session.declare_subscriber(RELAY_REPLY, self._on_reply)

    def _on_reply(self, sample: zenoh.Sample) -> None:
        self._reply = sample.payload.to_bytes()
        self._answered.set()

    def ask(self, text: str, timeout: float = 1.0) -> bytes | None:
        self._answered.clear()
        self._pub.put(text)
        return self._reply if self._answered.wait(timeout) else None

    def battery(self) -> int:
        reply = self.ask("battery?")
        if reply is None:
            raise TimeoutError("relay: no answer to battery? within 1 s")
        return int(reply)

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()


def _timed_reads(read: Callable[[], object], n: int) -> list[float]:
    """ms of each of `n` calls to `read`, spaced at twice the driver's pacing interval."""
    reads = []
    for _ in range(n):
        time.sleep(2 * PACING_MS / 1000.0)
        t0 = time.perf_counter()
        read()
        reads.append((time.perf_counter() - t0) * 1000.0)
    return reads


def measure_project(
    endpoint: str, relay: RelayReads, n: int, moves: int
) -> tuple[list[float], list[float], list[float]]:
    """Drone 1's reads alternated with the relay's, then drone 1's moves."""
    conn = Connection(endpoint)
    reads: list[float] = []
    relayed: list[float] = []
    try:
        with Drone("1", connection=conn) as d:
            d.battery()
            relay.battery()
            for block in range(BLOCKS):
                size = n // BLOCKS + (1 if block < n % BLOCKS else 0)
                reads += _timed_reads(d.battery, size)
                relayed += _timed_reads(relay.battery, size)
            d.takeoff()
            returns = []
            for k in range(moves):
                event = d.call("forward" if k % 2 == 0 else "back", MOVE_CM)
                returns.append((time.time() - event.t) * 1000.0)
            d.land()
    finally:
        conn.close()
    return reads, relayed, returns


def measure_djitellopy(drone_ip: str, local_ip: str, n: int, moves: int) -> tuple[list[float], list[float]]:
    received: list[tuple[float, bytes]] = []
    tello = local_tello(drone_ip, local_ip, received)
    tello.connect()
    reads = _timed_reads(tello.query_battery, n)
    tello.takeoff()
    returns = []
    for k in range(moves):
        (tello.move_forward if k % 2 == 0 else tello.move_back)(MOVE_CM)
        done = time.time()
        ok_at = max(t for t, data in received if data.strip() == b"ok")
        returns.append((done - ok_at) * 1000.0)
    tello.land()
    return reads, returns


def run(n: int = 300, moves: int = 20) -> dict[str, object]:
    bases = private_bases()
    with Stack("client_latency", ["1", "2", str(RELAY_DRONE)], bases) as stack:
        endpoint = stack.router()
        stack.start_service("sim", "--no-noise")
        stack.start_service("driver", "--pacing", str(PACING_MS / 1000.0), ids=["1"])
        stack.start_relay(
            "relay",
            "--key",
            RELAY_CMD,
            "--bind",
            nth_address(bases.driver, 31),
            "--to",
            f"{drone_address(bases.sim, RELAY_DRONE)}:8889",
            "--reply-key",
            RELAY_REPLY,
        )
        with open_session(endpoint) as session:
            wait_alive(session, ["1"], "driver")
            relay = RelayReads(session)
            try:
                # "command" until the drone's "ok" comes back: the relay's subscriptions are up
                wait_until(lambda: relay.ask("command", 0.2) == b"ok", 15.0, interval=0.1, what="the relay")
                time.sleep(1.0)
                project_reads, relay_reads, project_returns = measure_project(endpoint, relay, n, moves)
            finally:
                relay.close()
        dji_reads, dji_returns = measure_djitellopy(
            drone_address(bases.sim, 2), nth_address(bases.driver, 30), n, moves
        )
        stack.check_alive()
    return {
        "n_reads": n,
        "n_moves": moves,
        "driver_pacing_ms": PACING_MS,
        "read_interval_ms": 2 * PACING_MS,
        "battery_read_ms": {
            "tello_twin": measurement.percentiles(project_reads),
            "bare relay": measurement.percentiles(relay_reads),
            "djitellopy": measurement.percentiles(dji_reads),
        },
        "move_return_after_ok_ms": {
            "tello_twin": measurement.percentiles(project_returns),
            "djitellopy": measurement.percentiles(dji_returns),
        },
        "goals": {"read_p50_ms": 2.0, "read_p99_ms": 5.0, "move_return_ms": 20.0},
    }


def report(result: dict[str, object]) -> None:
    rows = []
    for figure in ("battery_read_ms", "move_return_after_ok_ms"):
        for path, p in result[figure].items():  # type: ignore[attr-defined]
            rows.append([figure, path, p["p50"], p["p90"], p["p99"], p["max"]])
    reporting.print_table(
        f"Client API latency ({result['n_reads']} reads, {result['n_moves']} moves; ms)",
        ["figure", "path", "p50", "p90", "p99", "max"],
        rows,
        left=2,
    )
    reads = cast(dict[str, dict[str, float]], result["battery_read_ms"])
    ours, floor = reads["tello_twin"], reads["bare relay"]
    goals = cast(dict[str, float], result["goals"])
    print(
        f"  battery(): p50 {ours['p50']} ms (goal <= {goals['read_p50_ms']:g}: "
        f"{'met' if ours['p50'] <= goals['read_p50_ms'] else 'NOT met'}), p99 {ours['p99']} ms (goal <= "
        f"{goals['read_p99_ms']:g}: {'met' if ours['p99'] <= goals['read_p99_ms'] else 'NOT met'}); "
        f"the bare relay's p50 {floor['p50']} ms, p99 {floor['p99']} ms: the driver and the API add "
        f"{ours['p50'] - floor['p50']:.2f} ms at p50 ({ours['p50'] / floor['p50']:.2f}x the floor)"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=300, help="battery reads per path (default 300)")
    parser.add_argument("--moves", type=int, default=20, help="moves per path (default 20)")
    parser.add_argument("--quick", action="store_true", help="100 reads and 10 moves per path")
    args = parser.parse_args(argv)
    result = run(100, 10) if args.quick else run(args.n, args.moves)
    report(result)
    print(f"wrote {reporting.write_result('client_latency', result)}")


if __name__ == "__main__":
    main()
