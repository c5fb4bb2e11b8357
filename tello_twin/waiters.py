"""How a call waits for its outcome: a blocked thread (Drone) or an asyncio task (AsyncDrone).

The link resolves a waiter from Zenoh's callback thread, once: with the
outcome, or with the error that ended the wait (the driver went away). Each
shape hands it over with one wake-up and nothing more: a released lock for a
thread, one call_soon_threadsafe for a loop. The concurrent.futures.Future
(and asyncio.wrap_future with asyncio.wait_for) they replace run a Python
condition variable on both threads and, for a task, two more turns of the
loop, on the path of every answered read.

A wait that times out raises TimeoutError, as a Future's does; the caller
then forgets its token, so that a late outcome finds no waiter.
"""

from __future__ import annotations

import asyncio
import threading
from typing import Protocol

from common.outcome import Outcome


class Waiter(Protocol):
    """What the link resolves, from Zenoh's thread."""

    def resolve(self, outcome: Outcome) -> None: ...

    def fail(self, error: BaseException) -> None: ...


class ThreadWaiter:
    """For a blocking call: the caller sleeps on a lock that the resolving thread releases."""

    __slots__ = ("_done", "_error", "_outcome")

    def __init__(self) -> None:
        self._done = threading.Lock()
        self._done.acquire()
        self._outcome: Outcome | None = None
        self._error: BaseException | None = None

    def resolve(self, outcome: Outcome) -> None:
        self._outcome = outcome
        self._done.release()

    def fail(self, error: BaseException) -> None:
        self._error = error
        self._done.release()

    def result(self, timeout: float) -> Outcome:
        """The outcome; TimeoutError if none came within `timeout` s, or the error the wait ended in."""
        if not self._done.acquire(timeout=timeout):
            raise TimeoutError
        if self._error is not None:
            raise self._error
        assert self._outcome is not None
        return self._outcome


class AsyncWaiter:
    """For a coroutine: a future of the caller's loop, settled on that loop."""

    __slots__ = ("_future", "_loop")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._future: asyncio.Future[Outcome] = loop.create_future()

    def resolve(self, outcome: Outcome) -> None:
        self._hand_over(outcome, None)

    def fail(self, error: BaseException) -> None:
        self._hand_over(None, error)

    def _hand_over(self, outcome: Outcome | None, error: BaseException | None) -> None:
        try:
            self._loop.call_soon_threadsafe(self._settle, outcome, error)
        except RuntimeError:
            pass  # the loop has closed: nobody waits any more

    def _settle(self, outcome: Outcome | None, error: BaseException | None) -> None:
        if self._future.done():
            return  # timed out or cancelled just before
        if error is not None:
            self._future.set_exception(error)
        else:
            assert outcome is not None
            self._future.set_result(outcome)

    def _expire(self) -> None:
        self._settle(None, TimeoutError())

    async def result(self, timeout: float) -> Outcome:
        """As ThreadWaiter.result; a cancelled caller cancels the wait."""
        expiry = self._loop.call_later(timeout, self._expire)
        try:
            return await self._future
        finally:
            expiry.cancel()
