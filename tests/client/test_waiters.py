"""How a call waits: resolved from another thread, failed, timed out, and a late answer after a timeout."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from common.models import Event
from common.outcome import Outcome
from tello_twin.errors import NoDriver
from tello_twin.waiters import AsyncWaiter, ThreadWaiter


def _outcome() -> Outcome:
    return Outcome(
        "t1", "done", Event(type="answered", id="1", t=0.0, cmd="battery?", reply="87", token="t1")
    )


def _later(fn: object, *args: object) -> None:
    threading.Timer(0.05, fn, args).start()  # type: ignore[arg-type]


@pytest.mark.timeout(10)
def test_a_thread_waiter_returns_the_outcome_resolved_on_another_thread() -> None:
    waiter = ThreadWaiter()
    outcome = _outcome()
    _later(waiter.resolve, outcome)
    assert waiter.result(5.0) is outcome


@pytest.mark.timeout(10)
def test_a_thread_waiter_raises_the_error_it_failed_with() -> None:
    waiter = ThreadWaiter()
    _later(waiter.fail, NoDriver("1", "battery?", "the driver of drone 1 went away"))
    with pytest.raises(NoDriver, match="went away"):
        waiter.result(5.0)


@pytest.mark.timeout(10)
def test_a_thread_waiter_times_out() -> None:
    t0 = time.monotonic()
    with pytest.raises(TimeoutError):
        ThreadWaiter().result(0.1)
    assert time.monotonic() - t0 >= 0.1


@pytest.mark.timeout(10)
def test_an_async_waiter_returns_the_outcome_resolved_on_another_thread() -> None:
    async def main() -> None:
        waiter = AsyncWaiter(asyncio.get_running_loop())
        outcome = _outcome()
        _later(waiter.resolve, outcome)
        assert await waiter.result(5.0) is outcome

    asyncio.run(main())


@pytest.mark.timeout(10)
def test_an_async_waiter_raises_the_error_it_failed_with() -> None:
    async def main() -> None:
        waiter = AsyncWaiter(asyncio.get_running_loop())
        _later(waiter.fail, NoDriver("1", "battery?", "the driver of drone 1 went away"))
        with pytest.raises(NoDriver, match="went away"):
            await waiter.result(5.0)

    asyncio.run(main())


@pytest.mark.timeout(10)
def test_an_async_waiter_times_out_and_a_late_outcome_is_harmless() -> None:
    async def main() -> None:
        waiter = AsyncWaiter(asyncio.get_running_loop())
        with pytest.raises(TimeoutError):
            await waiter.result(0.1)
        waiter.resolve(_outcome())  # after the timeout: settles nothing, raises nothing
        await asyncio.sleep(0.05)

    asyncio.run(main())


@pytest.mark.timeout(10)
def test_resolving_after_the_loop_closed_is_harmless() -> None:
    loop = asyncio.new_event_loop()
    waiter = AsyncWaiter(loop)
    loop.close()
    waiter.resolve(_outcome())
