"""Route cost: the receiving thread's CPU in a wildcard subscriber, by what its session has declared.

One router; this process publishes 200 keys (`bench/<i>/state`) at 10 Hz,
and a subscriber process of its own receives them all on one wildcard
subscription (`bench/*/*`, into a FIFO channel that a Python thread empties,
as common.intake does), with

- `subscriber only`: nothing else declared;
- `+ 400 resources`: 200 publishers and 200 liveliness tokens declared
  besides, as a fleet twin has;
- `+ 400 resources, keys declared`: those, and the 200 received keys declared
  with common.session.declare_keyexprs.

The figure is the CPU of the subscriber's Zenoh receiving threads (`rx-*`, from
/proc) over the window. Zenoh caches an incoming sample's route on the
session's resource for its key; a key without one gets its route computed
for every sample, against every resource of the session.

    python bench/route_cost.py [--seconds 8]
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

from bench import reporting  # noqa: E402
from bench.stack import READY, Stack, open_session, publish_streams, ready_child  # noqa: E402
from common.session import declare_keyexprs  # noqa: E402
from tests.support.procstat import CLK_TCK, thread_ticks  # noqa: E402

KEYS = 200
RATE_HZ = 10.0
WARM_UP_S = 2.0
VARIANTS = ("subscriber only", "+ 400 resources", "+ 400 resources, keys declared")


def subscriber(variant: str, endpoint: str, seconds: float) -> None:
    """The measured process: prints the CPU % of its receiving threads over the window."""
    with open_session(endpoint) as session:
        held: list[object] = []
        if variant != VARIANTS[0]:
            held += [session.declare_publisher(f"bench/{i}/pose") for i in range(KEYS)]
            held += [session.liveliness().declare_token(f"bench/{i}/alive") for i in range(KEYS)]
        if variant == VARIANTS[2]:
            held += declare_keyexprs(session, (f"bench/{i}/state" for i in range(KEYS)))
        sub = session.declare_subscriber("bench/*/*", zenoh.handlers.FifoChannel(100_000))
        threading.Thread(target=_drain, args=(sub.handler,), daemon=True).start()
        print(READY, flush=True)
        time.sleep(WARM_UP_S)
        before = thread_ticks(os.getpid())
        time.sleep(seconds)
        after = thread_ticks(os.getpid())
        sub.undeclare()
    rx = sum(t - before.get(tid, (kind, 0))[1] for tid, (kind, t) in after.items() if kind == "rx")
    print(round(100.0 * rx / CLK_TCK / seconds, 2), flush=True)


def _drain(channel: zenoh.handlers.Handler[zenoh.Sample]) -> None:
    while True:
        try:
            channel.recv()
        except zenoh.ZError:
            return


def measure(endpoint: str, variant: str, seconds: float) -> float:
    with ready_child(__file__, "--subscriber", variant, endpoint, "--seconds", str(seconds)) as proc:
        with open_session(endpoint) as session:
            state_keys = [f"bench/{i}/state" for i in range(KEYS)]
            publish_streams(session, state_keys, RATE_HZ, WARM_UP_S + seconds + 0.5, b"x" * 150)
            out, _ = proc.communicate(timeout=30)
    return float(out.strip())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument(
        "--seconds", type=float, default=8.0, help="measured window per variant (default 8 s)"
    )
    parser.add_argument("--subscriber", nargs=2, metavar=("VARIANT", "ENDPOINT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.subscriber:
        subscriber(args.subscriber[0], args.subscriber[1], args.seconds)
        return
    with Stack("route_cost") as stack:
        endpoint = stack.router()
        rows = {variant: measure(endpoint, variant, args.seconds) for variant in VARIANTS}
    reporting.print_table(
        f"Receiving threads' CPU, one wildcard subscriber, {KEYS} keys at {RATE_HZ:g} Hz, {args.seconds:g} s",
        ["subscriber's session", "rx cpu %"],
        [[v, pct] for v, pct in rows.items()],
    )
    result = {"keys": KEYS, "rate_hz": RATE_HZ, "seconds": args.seconds, "rx_cpu_percent": rows}
    print(f"wrote {reporting.write_result('route_cost', result)}")


if __name__ == "__main__":
    main()
