import threading

import zenoh

from common import codec, keys
from common.models import Command
from common.session import decoded, in_arrival_order, put_bytes, put_msg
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


def test_callbacks_in_arrival_order_see_several_keys_samples_in_the_order_they_were_put(
    router: str, zsession: zenoh.Session
):
    sent = [(f"order/{k % 3}", str(k).encode()) for k in range(600)]
    got: list[tuple[str, bytes]] = []
    done = threading.Event()

    def on(sample: zenoh.Sample) -> None:
        got.append((str(sample.key_expr), sample.payload.to_bytes()))
        if len(got) == len(sent):
            done.set()

    with zenoh.open(client_config(router)) as other:
        subs = [other.declare_subscriber(f"order/{k}", in_arrival_order(on)) for k in range(3)]
        probed = threading.Event()
        probe = other.declare_subscriber("order/probe", in_arrival_order(lambda s: probed.set()))
        for _ in range(50):  # the subscriptions have reached the router once a probe comes through
            put_bytes(zsession, "order/probe", b"")
            if probed.wait(0.1):
                break
        for key, payload in sent:
            put_bytes(zsession, key, payload)
        assert done.wait(10.0), f"{len(got)} of {len(sent)} samples arrived"
        for sub in [*subs, probe]:
            sub.undeclare()
    assert got == sent
