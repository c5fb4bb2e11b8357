"""The least a Zenoh-to-UDP bridge can do: each sample on a key is sent at once as a datagram (cmd_latency's floor).

With --reply-key, each datagram that comes back is put at once on that key,
so that a read through it (client_latency's floor) is two router hops, two
Python callbacks and the drone's round trip, and nothing else.

python bench/zenoh_relay.py --zenoh tcp/127.0.0.1:PORT --key tello/1/cmd --bind IP --to IP:PORT [--reply-key KEY]
"""

from __future__ import annotations

import argparse
import socket
import sys
import threading
from pathlib import Path

import zenoh

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.cli import stop_event  # noqa: E402
from common.session import open_session  # noqa: E402


def _answer(sock: socket.socket, reply: zenoh.Publisher, stop: threading.Event) -> None:
    sock.settimeout(0.2)  # to see `stop` in time: the session must not close under a put
    while not stop.is_set():
        try:
            data = sock.recv(2048)
        except TimeoutError:
            continue
        reply.put(data)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zenoh", required=True)
    parser.add_argument("--key", required=True)
    parser.add_argument("--bind", required=True, help="local address to send from")
    parser.add_argument("--to", required=True, help="IP:PORT of the drone")
    parser.add_argument("--reply-key", help="put each datagram the drone sends back on this key")
    args = parser.parse_args()
    host, port = args.to.rsplit(":", 1)
    target = (host, int(port))
    stop = stop_event()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock, open_session(args.zenoh) as session:
        sock.bind((args.bind, 0))
        answers = None
        if args.reply_key:
            reply = session.declare_publisher(args.reply_key)
            answers = threading.Thread(target=_answer, args=(sock, reply, stop), name="answers")
            answers.start()
        sub = session.declare_subscriber(args.key, lambda s: sock.sendto(s.payload.to_bytes(), target))
        stop.wait()
        sub.undeclare()
        if answers is not None:
            answers.join()
            reply.undeclare()


if __name__ == "__main__":
    main()
