import threading

import zenoh

from common import codec, keys
from common.models import Command
from common.session import decoded, put_bytes, put_msg
from tests.support import client_config


def test_a_client_put_reaches_a_subscriber_through_the_router(router: str, zsession: zenoh.Session):
    got: list[Command] = []
    done = threading.Event()

    def on(sample: zenoh.Sample) -> None:
        got.append(codec.decode(sample.payload.to_bytes(), Command))
        done.set()

    with zenoh.open(client_config(router)) as other:
        sub = other.declare_subscriber(keys.cmd("1"), on)
        for _ in range(50):
            put_msg(zsession, keys.cmd("1"), Command.from_text("forward 50"))
            if done.wait(0.1):
                break
        sub.undeclare()
    assert got[0].sdk_text() == "forward 50"


def test_a_decoded_subscriber_drops_what_does_not_decode_and_hands_on_the_rest(
    router: str, zsession: zenoh.Session
):
    got: list[Command] = []
    done = threading.Event()

    def on(command: Command) -> None:
        got.append(command)
        done.set()

    with zenoh.open(client_config(router)) as other:
        sub = other.declare_subscriber(keys.cmd("1"), decoded(Command, on))
        for _ in range(50):
            put_bytes(zsession, keys.cmd("1"), b"\xc1 not msgpack")
            put_msg(zsession, keys.cmd("1"), Command.from_text("forward 50"))
            if done.wait(0.1):
                break
        sub.undeclare()
    assert [c.sdk_text() for c in got][:1] == ["forward 50"]
    assert all(c.sdk_text() == "forward 50" for c in got)
