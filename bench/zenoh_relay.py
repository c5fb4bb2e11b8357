"""The least a Zenoh-to-UDP bridge can do: each sample on a key is sent at once as a datagram (cmd_latency's floor).

python bench/zenoh_relay.py --zenoh tcp/127.0.0.1:PORT --key tello/1/cmd --bind IP --to IP:PORT
"""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.cli import stop_event  # noqa: E402
from common.session import open_session  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zenoh", required=True)
    parser.add_argument("--key", required=True)
    parser.add_argument("--bind", required=True, help="local address to send from")
    parser.add_argument("--to", required=True, help="IP:PORT of the drone")
    args = parser.parse_args()
    host, port = args.to.rsplit(":", 1)
    target = (host, int(port))
    stop = stop_event()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock, open_session(args.zenoh) as session:
        sock.bind((args.bind, 0))
        sub = session.declare_subscriber(args.key, lambda s: sock.sendto(s.payload.to_bytes(), target))
        stop.wait()
        sub.undeclare()


if __name__ == "__main__":
    main()
