"""bench/zenoh_relay.py, the latency benches' floor: what it takes in comes out unchanged where it is told."""

from __future__ import annotations

import queue
import socket
import threading

import pytest
import zenoh

from tests.support import Processes, free_udp_port, wait_until

RELAY = "bench/zenoh_relay.py"


def received_on(session: zenoh.Session, key: str) -> tuple[zenoh.Subscriber[None], queue.Queue[bytes]]:
    got: queue.Queue[bytes] = queue.Queue()
    return session.declare_subscriber(key, lambda s: got.put(s.payload.to_bytes())), got


@pytest.mark.timeout(60)
def test_datagrams_come_out_on_the_key_and_one_hop_further(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    port = free_udp_port()
    procs.start(
        "relay-udp", RELAY, "--zenoh", router, "--listen", f"127.0.0.1:{port}", "--put-key", "floor/state"
    )
    procs.start("relay-hop", RELAY, "--zenoh", router, "--key", "floor/state", "--put-key", "floor/pose")
    sub, got = received_on(zsession, "floor/pose")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as drone:

        def through() -> bool:
            drone.sendto(b"probe", ("127.0.0.1", port))
            try:
                return got.get(timeout=0.2) == b"probe"
            except queue.Empty:
                return False

        wait_until(through, 20.0, what="a datagram through both relays")
        drone.sendto(b"pitch:0;time:42;", ("127.0.0.1", port))
        while (data := got.get(timeout=5.0)) == b"probe":
            pass
    sub.undeclare()
    assert data == b"pitch:0;time:42;"


@pytest.mark.timeout(60)
def test_a_read_goes_to_the_drone_and_its_answer_comes_back_on_the_reply_key(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as drone:
        drone.bind(("127.0.0.1", 0))
        drone.settimeout(0.2)
        stop = threading.Event()

        def answer() -> None:
            while not stop.is_set():
                try:
                    data, sender = drone.recvfrom(2048)
                except TimeoutError:
                    continue
                drone.sendto(b"87" if data == b"battery?" else b"ok", sender)

        answering = threading.Thread(target=answer)
        answering.start()
        try:
            to = f"127.0.0.1:{drone.getsockname()[1]}"
            procs.start(
                "relay",
                RELAY,
                "--zenoh",
                router,
                "--key",
                "relay/cmd",
                "--bind",
                "127.0.0.1",
                "--to",
                to,
                "--reply-key",
                "relay/reply",
            )
            sub, got = received_on(zsession, "relay/reply")

            def answered() -> bool:
                zsession.put("relay/cmd", "command")
                try:
                    return got.get(timeout=0.2) == b"ok"
                except queue.Empty:
                    return False

            wait_until(answered, 20.0, what="an answer through the relay")
            zsession.put("relay/cmd", "battery?")
            while (reply := got.get(timeout=5.0)) == b"ok":
                pass
            sub.undeclare()
        finally:
            stop.set()
            answering.join()
    assert reply == b"87"


@pytest.mark.timeout(30)
def test_a_relay_from_udp_to_udp_is_refused(procs: Processes, router: str) -> None:
    proc = procs.start(
        "relay",
        RELAY,
        "--zenoh",
        router,
        "--listen",
        "127.0.0.1:9",
        "--to",
        "127.0.0.1:9",
        "--bind",
        "127.0.0.1",
    )
    assert proc.popen.wait(20) == 2  # argparse's usage error: --listen needs --put-key
