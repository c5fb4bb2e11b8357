import threading

import zenoh

from common import codec, keys
from common.models import Command
from common.session import put_msg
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
