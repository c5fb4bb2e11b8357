"""A stream read with `async for` in one asyncio.run and then in another wakes each loop in turn."""

from __future__ import annotations

import asyncio
import threading

from tello_twin.streams import Buffered


def push_soon(stream: Buffered[int], value: int) -> None:
    threading.Timer(0.05, stream._push, (value,)).start()


def test_a_stream_outlives_the_event_loop_that_read_it_first() -> None:
    stream: Buffered[int] = Buffered(maxlen=8)

    async def first() -> int:
        push_soon(stream, 1)
        return await anext(stream)

    assert asyncio.run(first()) == 1
    stream._push(2)  # the first loop has ended: Zenoh's thread must not fail handing this over

    async def second() -> list[int]:
        push_soon(stream, 3)
        return [await anext(stream), await anext(stream)]

    assert asyncio.run(second()) == [2, 3]
    stream.close()
    assert list(stream) == []
