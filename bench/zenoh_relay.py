"""The least a bridge can do: each sample or datagram passed on at once, unread (the latency benches' floors).

It takes from a Zenoh key (--key) or a UDP port (--listen) and passes to a
drone's UDP port (--to, from --bind) or a Zenoh key (--put-key):

- --key K --bind IP --to IP:PORT: Zenoh to the drone (cmd_latency's floor);
  with --reply-key R, each datagram the drone sends back is put on R, so that
  a read through it is two router hops, two Python callbacks and the drone's
  round trip, and nothing else (client_latency's floor);
- --listen IP:PORT --put-key K: the drone's datagrams onto Zenoh, and
  --key K --put-key K2: one Zenoh hop more (state_latency's floor, a relay
  where the driver stands and one where the twin stands).

python bench/zenoh_relay.py --zenoh tcp/127.0.0.1:PORT (--key K | --listen IP:PORT) (--to IP:PORT --bind IP | --put-key K)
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


def _address(text: str) -> tuple[str, int]:
    host, port = text.rsplit(":", 1)
    return host, int(port)


def _forward(sock: socket.socket, pub: zenoh.Publisher, stop: threading.Event) -> None:
    """Each datagram `sock` receives, put on `pub`, until `stop`."""
    sock.settimeout(0.2)  # to see `stop` in time: the session must not close under a put
    while not stop.is_set():
        try:
            data = sock.recv(2048)
        except TimeoutError:
            continue
        pub.put(data)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zenoh", required=True)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--key", help="take the samples of this key")
    source.add_argument("--listen", metavar="IP:PORT", help="take the datagrams that come to this port")
    sink = parser.add_mutually_exclusive_group(required=True)
    sink.add_argument("--to", metavar="IP:PORT", help="send to this UDP port (of the drone)")
    sink.add_argument("--put-key", help="put on this key")
    parser.add_argument("--bind", help="local address to send from (with --to)")
    parser.add_argument("--reply-key", help="put each datagram the drone sends back on this key (with --to)")
    args = parser.parse_args()
    if args.to and not args.bind:
        parser.error("--to needs --bind")
    if args.reply_key and not args.to:
        parser.error("--reply-key needs --to")
    if args.listen and not args.put_key:
        parser.error("--listen needs --put-key")
    stop = stop_event()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock, open_session(args.zenoh) as session:
        declared: list[zenoh.Publisher | zenoh.Subscriber[None]] = []
        readers: list[threading.Thread] = []

        def read_into(key: str) -> None:
            pub = session.declare_publisher(key)
            declared.append(pub)
            readers.append(threading.Thread(target=_forward, args=(sock, pub, stop), name="datagrams"))

        if args.to:
            sock.bind((args.bind, 0))
            target = _address(args.to)
            if args.reply_key:
                read_into(args.reply_key)
        if args.listen:
            sock.bind(_address(args.listen))
            read_into(args.put_key)
        elif args.to:
            declared.append(
                session.declare_subscriber(args.key, lambda s: sock.sendto(s.payload.to_bytes(), target))
            )
        else:
            onward = session.declare_publisher(args.put_key)
            declared.append(onward)
            declared.append(session.declare_subscriber(args.key, lambda s: onward.put(s.payload.to_bytes())))
        for reader in readers:
            reader.start()
        stop.wait()
        for reader in readers:
            reader.join()
        for decl in reversed(declared):  # subscribers first: no callback puts on an undeclared publisher
            decl.undeclare()


if __name__ == "__main__":
    main()
