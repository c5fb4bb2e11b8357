"""Callback cost: CPU per sample of a subscriber process, by where its callbacks run.

A subscriber process (three wildcard subscribers, as the twin's fleet mode
declares) receives the samples of 200 publishers at 10 Hz each from this
process, for a measured window, with its callbacks run

- `default`: on zenoh-python's own thread per subscriber (callbacks of
  different subscribers race, so samples of different keys can be handled out
  of order),
- `receiving thread`: on Zenoh's receiving thread (`indirect=False`), in the
  order the samples came,
- `in_arrival_order`: as the last, through common.session.in_arrival_order,
  which keeps the receiving thread's Python thread state between callbacks.

Each callback does the same ~10 us of Python work. The figure is the
subscriber's CPU time over the window divided by the samples it received.

    python bench/callback_cost.py [--seconds 10] [--publishers 200]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from bench import reporting  # noqa: E402
from bench.stack import READY, publish_streams, ready_child  # noqa: E402
from common.session import in_arrival_order  # noqa: E402
from tests.support import free_tcp_port  # noqa: E402

MODES = ("default", "receiving thread", "in_arrival_order")
RATE_HZ = 10.0
WARM_UP_S = 2.0


def _config(endpoint: str, listen: bool) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints" if listen else "connect/endpoints", json.dumps([endpoint]))
    return conf


def subscriber(mode: str, endpoint: str, seconds: float) -> None:
    """The measured process: prints `<samples> <cpu seconds>` over the window, after a warm-up."""
    received = [0]

    def work(sample: zenoh.Sample) -> None:
        sample.payload.to_bytes()
        received[0] += 1
        total = 0
        for i in range(200):
            total += i

    with zenoh.open(_config(endpoint, listen=True)) as session:
        subs = [_subscribe(session, f"bench/*/{k}", mode, work) for k in ("state", "cmd", "events")]
        print(READY, flush=True)
        time.sleep(WARM_UP_S)
        cpu0, n0 = time.process_time(), received[0]
        time.sleep(seconds)
        cpu1, n1 = time.process_time(), received[0]
        for sub in subs:
            sub.undeclare()
    print(n1 - n0, cpu1 - cpu0, flush=True)


def _subscribe(
    session: zenoh.Session, key: str, mode: str, work: Callable[[zenoh.Sample], None]
) -> zenoh.Subscriber[None]:
    if mode == "default":
        return session.declare_subscriber(key, work)
    if mode == "receiving thread":
        return session.declare_subscriber(key, zenoh.handlers.Callback(work, indirect=False))
    return session.declare_subscriber(key, in_arrival_order(work))


def measure(mode: str, publishers: int, seconds: float) -> dict[str, float]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ready_child(__file__, "--subscriber", mode, endpoint, "--seconds", str(seconds)) as proc:
        with zenoh.open(_config(endpoint, listen=False)) as session:
            state_keys = [f"bench/{i}/state" for i in range(publishers)]
            publish_streams(session, state_keys, RATE_HZ, WARM_UP_S + seconds + 0.5, b"x" * 200)
            out, _ = proc.communicate(timeout=30)
    samples, cpu = out.split()
    n = int(samples)
    return {
        "samples": n,
        "cpu_percent": round(100 * float(cpu) / seconds, 2),
        "us_per_sample": round(1e6 * float(cpu) / max(1, n), 2),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured window per mode (default 10 s)")
    parser.add_argument(
        "--publishers", type=int, default=200, help="keys published at 10 Hz each (default 200)"
    )
    parser.add_argument("--subscriber", nargs=2, metavar=("MODE", "ENDPOINT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.subscriber:
        subscriber(args.subscriber[0], args.subscriber[1], args.seconds)
        return
    rows = {mode: measure(mode, args.publishers, args.seconds) for mode in MODES}
    reporting.print_table(
        f"Subscriber CPU by callback thread ({args.publishers} keys at {RATE_HZ:g} Hz, {args.seconds:g} s)",
        ["callbacks", "samples", "cpu %", "us/sample"],
        [[m, r["samples"], r["cpu_percent"], r["us_per_sample"]] for m, r in rows.items()],
    )
    base = rows["default"]["us_per_sample"]
    for mode in MODES[1:]:
        print(f"  {mode}: {rows[mode]['us_per_sample'] / base:.2f}x the default's CPU per sample")
    result = {"publishers": args.publishers, "rate_hz": RATE_HZ, "seconds": args.seconds, "modes": rows}
    print(f"wrote {reporting.write_result('callback_cost', result)}")


if __name__ == "__main__":
    main()
