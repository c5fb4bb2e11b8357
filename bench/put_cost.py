"""Put cost: the publishing process's CPU per Zenoh put, alone or in bursts, at one rate.

One router, one subscriber to every key (in a process of its own, a ring
channel, so that it never slows the link), and this process publishing 200 keys at about 2000 puts a
second, as a 200-drone fleet's streams come, in bursts of 1, 2, 5, 10 and
20 puts (a burst of k every k x 0.5 ms). The same loop without the puts is
measured too and taken off, so that the figure is the puts' alone. This is
why common.outbox.Outbox puts a fleet's messages in bursts.

    python bench/put_cost.py [--seconds 6]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from bench import reporting  # noqa: E402
from bench.stack import READY, Stack, open_session, ready_child  # noqa: E402
from common.session import msgpack_publisher  # noqa: E402

KEYS = 200
GAP_S = 0.0005  # 2000 puts a second
BURSTS = (1, 2, 5, 10, 20)
PAYLOAD = b"x" * 150  # about a Pose's msgpack


def _loop(pubs: list[zenoh.Publisher] | None, burst: int, seconds: float) -> tuple[int, float]:
    """(messages, process CPU seconds) of `seconds` of bursts of `burst`, put when `pubs` is given."""
    n, cpu0 = 0, time.process_time()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for _ in range(burst):
            if pubs is not None:
                pubs[n % KEYS].put(PAYLOAD)
            n += 1
        time.sleep(GAP_S * burst)
    return n, time.process_time() - cpu0


def sink(endpoint: str) -> None:
    """The subscriber, a process of its own so that its receiving is not counted: until stdin closes."""
    with open_session(endpoint) as session:
        sub = session.declare_subscriber("bench/*/pose", zenoh.handlers.RingChannel(10000))
        print(READY, flush=True)
        sys.stdin.read()
        sub.undeclare()


def run(seconds: float) -> dict[str, object]:
    rows = []
    with Stack("put_cost") as stack:
        endpoint = stack.router()
        with ready_child(__file__, "--sink", endpoint) as proc, open_session(endpoint) as session:
            pubs = [msgpack_publisher(session, f"bench/{i}/pose") for i in range(KEYS)]
            time.sleep(1.0)
            for burst in BURSTS:
                n_idle, cpu_idle = _loop(None, burst, seconds)
                n, cpu = _loop(pubs, burst, seconds)
                per_put = 1e6 * (cpu / n - cpu_idle / n_idle)
                rows.append(
                    {"burst": burst, "puts_per_s": round(n / seconds), "us_per_put": round(per_put, 1)}
                )
            for pub in pubs:
                pub.undeclare()
            assert proc.stdin is not None
            proc.stdin.close()  # the sink's end
            proc.wait(timeout=10)
    return {"keys": KEYS, "seconds": seconds, "rows": rows}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument(
        "--seconds", type=float, default=6.0, help="measured time per burst size (default 6 s)"
    )
    parser.add_argument("--sink", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.sink:
        sink(args.sink)
        return
    result = run(args.seconds)
    rows = result["rows"]
    assert isinstance(rows, list)
    reporting.print_table(
        f"Zenoh put cost, {KEYS} keys at about {1 / GAP_S:.0f} puts a second (process CPU per put)",
        ["burst", "puts/s", "us/put"],
        [[r["burst"], r["puts_per_s"], r["us_per_put"]] for r in rows],
    )
    print(
        f"  a put alone costs {rows[0]['us_per_put'] / rows[-1]['us_per_put']:.1f}x one of a burst of {BURSTS[-1]}"
    )
    print(f"wrote {reporting.write_result('put_cost', result)}")


if __name__ == "__main__":
    main()
