"""Zenoh session set-up shared by every service, and the thin helpers around it.

Default: a client of tcp/127.0.0.1:7447 that waits for the router forever
(services start in any order) and retries with back-off. Multicast scouting
is always off, so that nothing leaves loopback by default.
"""

from __future__ import annotations

import ctypes
import json
import logging
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import zenoh
from pydantic import BaseModel

from common import codec

T = TypeVar("T")
M = TypeVar("M", bound=BaseModel)

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
RETRY = {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 1.5}
CONTROLLER_LEASE_MS = 2000
# zenoh-python has no constant for it; the MIME string is what docs/design.md ("Payloads") names.
MSGPACK_ENCODING = zenoh.Encoding(codec.MSGPACK)


class SessionConfigError(ValueError):
    """A --zenoh value that is neither a readable config file nor an endpoint."""


def make_config(zenoh_arg: str | None = None, lease_ms: int | None = None) -> zenoh.Config:
    """Build a client config from `--zenoh`: a JSON5 file, or an endpoint such as tcp/127.0.0.1:7447.

    `lease_ms` shortens the link lease, so that a frozen process loses its
    liveliness tokens after that time (controllers use CONTROLLER_LEASE_MS).
    """
    if zenoh_arg and not _is_endpoint(zenoh_arg):
        path = Path(zenoh_arg)
        if not path.is_file():
            raise SessionConfigError(
                f"--zenoh {zenoh_arg}: no such config file (or give an endpoint like {DEFAULT_ENDPOINT})"
            )
        try:
            conf = zenoh.Config.from_file(str(path))
        except Exception as exc:
            raise SessionConfigError(f"--zenoh {zenoh_arg}: invalid Zenoh config: {exc}") from None
    else:
        if zenoh_arg:
            _check_endpoint(zenoh_arg)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([zenoh_arg or DEFAULT_ENDPOINT]))
    _set_default(conf, "connect/timeout_ms", "-1")
    _set_default(conf, "connect/retry", json.dumps(RETRY))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if lease_ms is not None:
        conf.insert_json5("transport/link/tx/lease", str(lease_ms))
        conf.insert_json5("transport/link/tx/keep_alive", "4")
    return conf


def _is_endpoint(value: str) -> bool:
    return value.split("/", 1)[0] in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws")


def _check_endpoint(value: str) -> None:
    """SessionConfigError for an endpoint no router can ever answer at (a retry would wait for ever):
    an IP transport's address must end in a port 1..65535."""
    proto, _, address = value.partition("/")
    if proto == "unixsock-stream":
        return
    host, colon, port = address.split("#", 1)[0].rpartition(":")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise SessionConfigError(
            f"--zenoh {value}: not an endpoint (write it as {proto}/HOST:PORT, e.g. {DEFAULT_ENDPOINT})"
        )


def _set_default(conf: zenoh.Config, key: str, value: str) -> None:
    current = conf.get_json(key)
    if current in (None, "null") or (key == "connect/retry" and current in ("{}",)):
        conf.insert_json5(key, value)


@contextmanager
def open_session(zenoh_arg: str | None = None, lease_ms: int | None = None) -> Iterator[zenoh.Session]:
    """Open a session and always close it, so that the process can exit."""
    zenoh.try_init_log_from_env()
    session = zenoh.open(make_config(zenoh_arg, lease_ms))
    try:
        yield session
    finally:
        session.close()


def put_msg(session: zenoh.Session, key: str, msg: BaseModel) -> None:
    """Publish a message as msgpack; BLOCK congestion control, so a burst is not dropped."""
    put_bytes(session, key, codec.to_msgpack(msg))


def put_bytes(
    session: zenoh.Session, key: str, payload: bytes, encoding: zenoh.Encoding = MSGPACK_ENCODING
) -> None:
    """A put that a congested link delays rather than drops (commands, events, status)."""
    session.put(key, payload, encoding=encoding, congestion_control=zenoh.CongestionControl.BLOCK)


def msgpack_publisher(session: zenoh.Session, key: str, block: bool = True) -> zenoh.Publisher:
    """A declared publisher for a high-rate stream; BLOCK congestion control loses nothing (measured)."""
    return session.declare_publisher(
        key,
        encoding=MSGPACK_ENCODING,
        congestion_control=zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP,
    )


def put_quietly(pub: zenoh.Publisher, payload: bytes) -> None:
    """Put on a declared publisher from a stream's hot path: a ZError (the session closing) is no news."""
    try:
        pub.put(payload)
    except zenoh.ZError as exc:
        log.debug("not published on %s: %s", pub.key_expr, exc)


def declare_keyexprs(session: zenoh.Session, names: Iterable[str]) -> list[zenoh.KeyExpr]:
    """Declare the concrete keys that a wildcard subscriber of this session is to receive at a high rate.

    Zenoh caches the route of an incoming sample on the session's resource for its key. A key the
    session has not declared has none, so for every one of its samples the receiving thread computes
    the route again, matching the key against every resource of the session. For a twin serving 200
    drones (400 publishers, 200 tokens) that took 9.4 % of a core at 10 Hz, and 2.0 % with each
    served drone's keys declared (bench/scale.py, docs/performance.md). Hold on to what this returns
    for as long as the samples come: a key expression that is dropped is undeclared.
    """
    return [session.declare_keyexpr(name) for name in names]


def query_format(query: zenoh.Query) -> str:
    """`json` (default) or `msgpack`, from `?format=` in the selector."""
    fmt = query.selector.parameters.get("format")
    return "msgpack" if fmt == "msgpack" else "json"


def query_param(query: zenoh.Query, name: str) -> str | None:
    return query.selector.parameters.get(name)


def reply_msg(query: zenoh.Query, key: str, msg: BaseModel | Sequence[BaseModel]) -> None:
    """Answer a query on the concrete `key`, in the format the selector asks for."""
    fmt = query_format(query)
    if isinstance(msg, BaseModel):
        payload, enc = codec.encode(msg, fmt)
    else:
        payload, enc = codec.encode_list(msg, fmt)
    query.reply(key, payload, encoding=zenoh.Encoding(enc))


def guarded(name: str, fn: Callable[[T], None]) -> Callable[[T], None]:
    """Wrap a Zenoh callback (a subscriber's Sample, a queryable's Query) so that one bad message
    is logged instead of killing the callback."""

    def wrapper(arg: T) -> None:
        try:
            fn(arg)
        except Exception:
            log.exception("%s: callback failed", name)

    return wrapper


def decoded(model: type[M], handle: Callable[[M], None]) -> Callable[[zenoh.Sample], None]:
    """A subscriber callback that hands each sample's payload, decoded as `model`, to `handle`; a payload
    that does not decode (another version's, another type's) is dropped, as every reader drops it."""

    def on_sample(sample: zenoh.Sample) -> None:
        if (msg := codec.decode_or_none(sample.payload.to_bytes(), model)) is not None:
            handle(msg)

    return on_sample


_registered = threading.local()


def in_arrival_order(callback: Callable[[zenoh.Sample], None]) -> zenoh.handlers.Callback[zenoh.Sample]:
    """A subscriber callback run on Zenoh's receiving thread, so that the samples of several subscribers
    reach it in the order they came over the link (zenoh-python's default runs each subscriber's
    callbacks on a thread of its own, and those threads race).

    A thread that Python did not start gets a Python thread state for each callback, made and freed
    by pyo3's GIL guard: about 12 us a sample (bench/callback_cost.py, 2000 samples a second: 30.3 us
    a sample against 18.4 with the default). Taking the GIL state once more, the first time a
    receiving thread runs a callback, keeps that thread's state for the thread's life (CPython frees
    it only when its count falls to zero), and the cost is the default's again.
    """

    def run(sample: zenoh.Sample) -> None:
        if not getattr(_registered, "kept", False):
            ctypes.pythonapi.PyGILState_Ensure()
            _registered.kept = True
        callback(sample)

    return zenoh.handlers.Callback(run, indirect=False)
