"""The test's side of Zenoh: client configs, collectors of decoded messages, queries."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Generic, NamedTuple, TypeVar

import zenoh
from pydantic import BaseModel

from common import codec, keys
from common.liveliness import alive_keys
from tests.support.wait import wait_until

M = TypeVar("M", bound=BaseModel)

# Tests put with BLOCK so that a loaded machine delays their messages instead of dropping them.
BLOCK = zenoh.CongestionControl.BLOCK


def client_config(endpoint: str) -> zenoh.Config:
    from common.session import make_config

    return make_config(endpoint)


class Collector(Generic[M]):
    """Subscribes to a key and keeps every decoded message (undecodable ones are counted)."""

    def __init__(self, session: zenoh.Session, key: str, model: type[M]):
        self.model = model
        self.items: list[M] = []
        self.bad = 0
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        try:
            msg = codec.decode(sample.payload.to_bytes(), self.model)
        except codec.DecodeError:
            self.bad += 1
            return
        with self._lock:
            self.items.append(msg)

    def snapshot(self) -> list[M]:
        with self._lock:
            return list(self.items)

    def last(self) -> M | None:
        with self._lock:
            return self.items[-1] if self.items else None

    def wait_for(self, predicate: Callable[[M], bool], timeout: float, what: str = "message") -> M:
        def find() -> M | None:
            for item in self.snapshot():
                if predicate(item):
                    return item
            return None

        return wait_until(find, timeout, what=what)

    def close(self) -> None:
        self._sub.undeclare()


class RawSample(NamedTuple):
    key: str
    payload: bytes
    encoding: str


class Inbox:
    """Subscribes to a key and keeps every sample as it came, undecoded."""

    def __init__(self, session: zenoh.Session, key: str):
        self.key = key
        self.samples: list[RawSample] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append(
                RawSample(str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding))
            )

    @property
    def payloads(self) -> list[bytes]:
        with self._lock:
            return [s.payload for s in self.samples]

    def _has(self, payload: bytes) -> bool:
        return payload in self.payloads

    def wait(self, timeout: float = 5.0) -> list[RawSample]:
        """Every sample received, once there is one."""
        wait_until(lambda: self.samples, timeout, what=f"a sample on {self.key}")
        with self._lock:
            return list(self.samples)

    def marked(
        self, sender: zenoh.Session, marker: bytes = b"marker", timeout: float = 10.0
    ) -> list[RawSample]:
        """Put `marker` from `sender` and wait for it: what a put made earlier from anywhere would have
        brought has come by then (the router forwards in the order it received). Every sample but it."""
        sender.put(self.key, marker, congestion_control=BLOCK)
        wait_until(lambda: self._has(marker), timeout, what=f"the marker on {self.key}")
        with self._lock:
            return [s for s in self.samples if s.payload != marker]

    def reached_router(self, sender: zenoh.Session, timeout: float = 10.0) -> None:
        """Put probes on the key from `sender` (another session, one allowed to put there) until one
        arrives: the subscription has reached the router, and a put from anywhere now comes here. Then a
        last probe, which comes after every earlier one (one session's puts on one key keep their
        order), and the probes are forgotten."""

        def probed() -> bool:
            sender.put(self.key, b"probe", congestion_control=BLOCK)
            return self._has(b"probe")

        wait_until(probed, timeout, interval=0.1, what=f"the subscription to {self.key} at the router")
        self.marked(sender, b"probe-last", timeout)
        with self._lock:
            self.samples.clear()

    def wait_for(self, *payloads: bytes, timeout: float = 5.0) -> list[bytes]:
        """Every payload received, once all of `payloads` have arrived (in any order: puts of
        different sessions are not ordered) and a little more time for anything else."""
        wait_until(lambda: all(p in self.payloads for p in payloads), timeout, what=f"{payloads!r}")
        time.sleep(0.2)
        return sorted(self.payloads)


def get_one(session: zenoh.Session, selector: str, model: type[M], timeout: float = 3.0) -> list[M]:
    """z_get `selector` and decode every OK reply into `model`."""
    out: list[M] = []
    for reply in session.get(selector, timeout=timeout):
        if reply.ok is not None:
            out.append(codec.decode(reply.ok.payload.to_bytes(), model))
    return out


def wait_alive(session: zenoh.Session, drone_ids: Sequence[str], service: str, timeout: float = 30.0) -> None:
    """Wait until every drone's `tello/<id>/alive/<service>` liveliness token is up."""
    wanted = {keys.alive(i, service) for i in drone_ids}

    def all_up() -> bool:
        return wanted <= alive_keys(session, keys.alive(keys.ANY, service), timeout=2.0)

    wait_until(all_up, timeout, interval=0.2, what=f"{service} tokens of {len(wanted)} drone(s)")
