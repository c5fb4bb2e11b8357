"""A call and its driver's token, through a real router: a driver that goes away fails the call at once."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import zenoh

from common import keys
from tello_twin import AsyncDrone, Connection, Drone, NoDriver
from tello_twin.connection import DRIVER_CHECK_S, DroneLink
from tests.support import wait_until


@contextmanager
def link_seeing_a_driver(
    router: str, zsession: zenoh.Session, drone_id: str
) -> Iterator[tuple[Connection, DroneLink, zenoh.LivelinessToken]]:
    """A connection whose link to `drone_id` has seen the driver's token, which this test holds."""
    token = zsession.liveliness().declare_token(keys.alive(drone_id, "driver"))
    conn = Connection(router)
    try:
        link = conn.link(drone_id)
        wait_until(link.driver_present, 10.0, what="the driver's token seen")
        yield conn, link, token
    finally:
        conn.close()


@pytest.mark.timeout(30)
def test_a_driver_gone_while_a_call_checks_for_it_fails_the_call_at_once(
    router: str, zsession: zenoh.Session
) -> None:
    with link_seeing_a_driver(router, zsession, "7") as (conn, link, token):
        checked = link.driver_present

        def token_goes_during_the_check() -> bool:
            present = checked()
            token.undeclare()
            wait_until(lambda: not link._driver_up, 10.0, what="the token's end seen")
            return present

        link.driver_present = token_goes_during_the_check  # type: ignore[method-assign]
        started = time.monotonic()
        with pytest.raises(NoDriver, match="the driver of drone 7 went away"):
            Drone("7", connection=conn, timeout=20.0).battery()
        assert time.monotonic() - started < 10.0  # failed, not waited out


@pytest.mark.timeout(60)
def test_a_driver_the_subscriber_still_holds_but_is_gone_ends_the_call_as_no_driver(
    router: str, zsession: zenoh.Session
) -> None:
    """A history subscriber can miss an undeclaration (common/liveliness.py): the call must not say timeout."""
    with link_seeing_a_driver(router, zsession, "8") as (conn, link, token):
        token.undeclare()
        wait_until(lambda: not link._driver_up, 10.0, what="the token's end seen")
        link._driver_up = True  # what the subscriber holds when it missed that end
        with pytest.raises(NoDriver, match=r"no outcome within 1 s, and no tello/8/alive/driver is alive"):
            Drone("8", connection=conn, timeout=1.0).battery()
        link._driver_up = True
        with pytest.raises(NoDriver, match=r"no outcome within 1 s, and no tello/8/alive/driver is alive"):
            asyncio.run(AsyncDrone("8", connection=conn, timeout=1.0).battery())
        started = time.monotonic()
        with pytest.raises(NoDriver, match="no driver serves drone 8"):
            Drone("8", connection=conn, timeout=20.0).battery()
        assert time.monotonic() - started < 10.0  # the second call fails at once, not after its timeout


@pytest.mark.timeout(30)
def test_a_driver_the_history_did_not_show_is_looked_for_once_not_on_every_call(
    router: str, zsession: zenoh.Session
) -> None:
    with link_seeing_a_driver(router, zsession, "9") as (_, link, _token):
        link._driver_up = False  # what the link holds while the subscriber's history has not shown it
        assert link.driver_present()  # found by the query, after waiting DRIVER_CHECK_S for the history
        started = time.monotonic()
        assert link.driver_present()
        assert time.monotonic() - started < DRIVER_CHECK_S / 2  # known now: no second wait


@pytest.mark.timeout(30)
def test_an_async_call_to_a_drone_without_a_driver_leaves_the_event_loop_running(router: str) -> None:
    """While the call looks for a driver that is not there (DRIVER_CHECK_S, then a query), the
    loop's other tasks go on: a mission's other drones are not held up by one drone's missing driver."""
    conn = Connection(router)
    try:

        async def main() -> float:
            gaps: list[float] = []
            done = asyncio.Event()

            async def ticker() -> None:
                last = time.monotonic()
                while not done.is_set():
                    await asyncio.sleep(0.01)
                    now = time.monotonic()
                    gaps.append(now - last)
                    last = now

            ticking = asyncio.create_task(ticker())
            with pytest.raises(NoDriver, match="no driver serves drone 98"):
                await AsyncDrone("98", connection=conn).battery()
            done.set()
            await ticking
            return max(gaps)

        assert asyncio.run(main()) < 0.8 * DRIVER_CHECK_S
    finally:
        conn.close()
