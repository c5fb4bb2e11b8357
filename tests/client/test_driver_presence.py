"""A call and its driver's token, through a real router: a driver that goes away fails the call at once."""

from __future__ import annotations

import time

import pytest
import zenoh

from common import keys
from tello_twin import Connection, Drone, NoDriver
from tests.support import wait_until


@pytest.mark.timeout(30)
def test_a_driver_gone_while_a_call_checks_for_it_fails_the_call_at_once(
    router: str, zsession: zenoh.Session
):
    token = zsession.liveliness().declare_token(keys.alive("7", "driver"))
    conn = Connection(router)
    try:
        link = conn.link("7")
        wait_until(link.driver_present, 10.0, what="the driver's token seen")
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
    finally:
        conn.close()
