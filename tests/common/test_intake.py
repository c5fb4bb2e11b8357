"""common.intake.BatchIntake through a real router: arrival order across keys, puts at a batch's end, close."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from common.intake import BatchIntake
from common.session import put_bytes
from tests.support import client_config, wait_until


class Handled:
    """What a BatchIntake handed over: (key, payload) in the order it did."""

    def __init__(self, expected: int = 0) -> None:
        self.items: list[tuple[str, bytes]] = []
        self.expected = expected
        self.done = threading.Event()
        self.any = threading.Event()

    def __call__(self, key: str, sample: zenoh.Sample) -> None:
        self.items.append((key, sample.payload.to_bytes()))
        self.any.set()
        if len(self.items) == self.expected:
            self.done.set()


def wait_subscribed(sender: zenoh.Session, key: str, handled: Handled) -> None:
    """Put on `key` until the intake has handled one: its subscription has reached the router. Then a
    last probe, handled after any earlier one still under way (one sender's puts on one key keep their
    order), before what was handled is forgotten."""
    for _ in range(50):
        put_bytes(sender, key, b"probe")
        if handled.any.wait(0.1):
            break
    put_bytes(sender, key, b"probe-last")
    wait_until(lambda: (key, b"probe-last") in handled.items, 10.0, what="the last probe handled")
    handled.items.clear()


def test_samples_of_several_keys_are_handled_in_the_order_they_were_put(
    router: str, zsession: zenoh.Session
) -> None:
    sent = [(f"intake/{k % 3}/{('state', 'cmd', 'events')[k % 3]}", str(k).encode()) for k in range(600)]
    handled = Handled(expected=len(sent))
    with zenoh.open(client_config(router)) as other:
        intake = BatchIntake(other, "intake/*/*", handled, "test")
        try:
            wait_subscribed(zsession, "intake/probe/state", handled)
            for key, payload in sent:
                put_bytes(zsession, key, payload)
            assert handled.done.wait(10.0), f"{len(handled.items)} of {len(sent)} samples handled"
        finally:
            intake.close()
    assert handled.items == sent


def test_what_a_batch_puts_goes_out_when_the_batch_is_done_and_from_elsewhere_at_once(
    router: str, zsession: zenoh.Session
) -> None:
    out: list[tuple[float, bytes]] = []
    listener = zsession.declare_subscriber(
        "intake/out", lambda s: out.append((time.monotonic(), s.payload.to_bytes()))
    )
    seen_during_batch: list[int] = []
    with zenoh.open(client_config(router)) as other:
        pub = other.declare_publisher("intake/out")
        ready = Handled()
        intake: BatchIntake

        def handle(key: str, sample: zenoh.Sample) -> None:
            if sample.payload.to_bytes().startswith(b"probe"):
                ready(key, sample)
                return
            intake.put(pub, b"from the batch")
            time.sleep(0.5)  # a put made at once would reach the test's subscriber meanwhile
            seen_during_batch.append(len(out))

        intake = BatchIntake(other, "intake/*/state", handle, "test")
        try:
            wait_subscribed(zsession, "intake/1/state", ready)
            put_bytes(zsession, "intake/1/state", b"frame")
            wait_until(lambda: len(out) == 1, 5.0, what="the batch's put")
            assert seen_during_batch == [0]
            assert out[0][1] == b"from the batch"

            sent = time.monotonic()
            intake.put(pub, b"from elsewhere")
            wait_until(lambda: len(out) == 2, 5.0, what="the put from the test's thread")
            assert out[1][1] == b"from elsewhere" and out[1][0] - sent < 0.5
        finally:
            intake.close()
            pub.undeclare()
            listener.undeclare()


def test_close_ends_the_thread_and_nothing_is_handled_after_it(router: str, zsession: zenoh.Session) -> None:
    handled = Handled()
    with zenoh.open(client_config(router)) as other:
        intake = BatchIntake(other, "intake/*/state", handled, "test")
        wait_subscribed(zsession, "intake/2/state", handled)
        intake.close()
        put_bytes(zsession, "intake/2/state", b"after close")
        time.sleep(0.3)
    assert not intake._thread.is_alive()
    assert handled.items == []


def test_a_sample_whose_handling_fails_is_logged_and_the_next_one_handled(
    router: str, zsession: zenoh.Session, caplog: pytest.LogCaptureFixture
) -> None:
    handled = Handled()

    def handle(key: str, sample: zenoh.Sample) -> None:
        if sample.payload.to_bytes() == b"bad":
            raise ValueError("a bad sample")
        handled(key, sample)

    with zenoh.open(client_config(router)) as other:
        intake = BatchIntake(other, "intake/*/state", handle, "test")
        try:
            wait_subscribed(zsession, "intake/3/state", handled)
            handled.expected = 2
            handled.done.clear()
            for payload in (b"bad", b"after", b"bad", b"last"):
                put_bytes(zsession, "intake/3/state", payload)
            assert handled.done.wait(5.0), handled.items
        finally:
            intake.close()
    assert [p for _, p in handled.items] == [b"after", b"last"]
    assert "a sample on intake/3/state failed" in caplog.text


def test_a_close_during_a_batch_lets_that_batch_finish_and_its_puts_go_out(
    router: str, zsession: zenoh.Session
) -> None:
    out: list[bytes] = []
    listener = zsession.declare_subscriber("intake/closing/out", lambda s: out.append(s.payload.to_bytes()))
    with zenoh.open(client_config(router)) as other:
        pub = other.declare_publisher("intake/closing/out")
        ready = Handled()
        started = threading.Event()
        intake: BatchIntake

        def handle(key: str, sample: zenoh.Sample) -> None:
            payload = sample.payload.to_bytes()
            if payload.startswith(b"probe"):
                ready(key, sample)
                return
            started.set()
            intake.put(pub, b"out of " + payload)
            time.sleep(0.2)  # the close comes while the batch runs

        intake = BatchIntake(other, "intake/*/state", handle, "test")
        try:
            wait_subscribed(zsession, "intake/3/state", ready)
            for k in range(3):
                put_bytes(zsession, "intake/3/state", b"frame %d" % k)
            assert started.wait(5.0)
            time.sleep(0.05)  # the other frames are in the channel by now
            intake.close()
            assert not intake._thread.is_alive()
            wait_until(lambda: len(out) == 3, 5.0, what="the closing batch's puts")
        finally:
            pub.undeclare()
            listener.undeclare()
    assert out == [b"out of frame 0", b"out of frame 1", b"out of frame 2"]
