"""A stream of one key's messages: `for pose in d.poses():` and `async for pose in d.poses():`.

Bounded: the buffer keeps the newest `maxlen` messages; when the reader is
slower than the stream the oldest are dropped and counted (`dropped`), so a
slow script sees fresh poses, never an ever-growing backlog. A stream ends
(the loop simply stops) when `close()` is called, when its drone is closed,
or after `idle_timeout` seconds without a message if one was given.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Generic, Self, TypeVar

import zenoh
from pydantic import BaseModel

from common import codec

M = TypeVar("M", bound=BaseModel)
T = TypeVar("T")

DEFAULT_MAXLEN = 64


class Buffered(Generic[T]):
    """The bounded buffer and its readers (sync and async); a subclass feeds it with `_push`."""

    def __init__(
        self,
        maxlen: int = DEFAULT_MAXLEN,
        idle_timeout: float | None = None,
        on_close: Callable[[Buffered[T]], None] | None = None,
    ):
        if maxlen < 1:
            raise ValueError("maxlen must be at least 1")
        self.idle_timeout = idle_timeout
        self.dropped = 0
        self._buf: deque[T] = deque()
        self._maxlen = maxlen
        self._cond = threading.Condition()
        self._closed = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._on_close = on_close

    def _push(self, msg: T) -> None:
        with self._cond:
            if self._closed:
                return
            if len(self._buf) >= self._maxlen:
                self._buf.popleft()
                self.dropped += 1
            self._buf.append(msg)
            self._cond.notify()
            loop, wake = self._loop, self._wake
        if loop is not None and wake is not None:
            _wake_up(loop, wake)

    def _stop_feeding(self) -> None:
        """Called once by close(), after the buffer is closed: undeclare what feeds it."""

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        with self._cond:
            if self._closed:
                return
            self._closed = True
            self._buf.clear()  # closing ends the loop at once, not after what is still buffered
            self._cond.notify_all()
            loop, wake = self._loop, self._wake
        self._stop_feeding()
        if loop is not None and wake is not None:
            _wake_up(loop, wake)
        if self._on_close is not None:
            self._on_close(self)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- sync --------------------------------------------------------------

    def __iter__(self) -> Iterator[T]:
        return self

    def __next__(self) -> T:
        deadline = None if self.idle_timeout is None else time.monotonic() + self.idle_timeout
        with self._cond:
            while not self._buf:
                if self._closed:
                    raise StopIteration
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    raise StopIteration
                self._cond.wait(remaining)
            return self._buf.popleft()

    # ---- async -------------------------------------------------------------

    def __aiter__(self) -> AsyncIterator[T]:
        return self

    async def __anext__(self) -> T:
        loop = asyncio.get_running_loop()
        with self._cond:
            if self._loop is not loop or self._wake is None:
                # A stream may be read from one asyncio.run after another: wake the loop reading now.
                self._loop, self._wake = loop, asyncio.Event()
            wake = self._wake
        deadline = None if self.idle_timeout is None else time.monotonic() + self.idle_timeout
        while True:
            wake.clear()
            with self._cond:
                if self._buf:
                    return self._buf.popleft()
                if self._closed:
                    raise StopAsyncIteration
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                raise StopAsyncIteration
            try:
                await asyncio.wait_for(wake.wait(), remaining)
            except TimeoutError:
                raise StopAsyncIteration from None


def _wake_up(loop: asyncio.AbstractEventLoop, wake: asyncio.Event) -> None:
    """Set `wake` in its loop, unless that loop has ended (its reader is gone; a sync reader may follow)."""
    try:
        loop.call_soon_threadsafe(wake.set)
    except RuntimeError:  # the loop is closed
        pass


class Stream(Buffered[M]):
    """One key's messages, decoded into `model` (undecodable payloads are skipped)."""

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        model: type[M],
        maxlen: int = DEFAULT_MAXLEN,
        idle_timeout: float | None = None,
        on_close: Callable[[Buffered[M]], None] | None = None,
    ):
        super().__init__(maxlen, idle_timeout, on_close)
        self.key = key
        self.model = model
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        msg = codec.decode_or_none(sample.payload.to_bytes(), self.model)
        if msg is not None:
            self._push(msg)

    def _stop_feeding(self) -> None:
        self._sub.undeclare()
