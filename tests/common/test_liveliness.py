"""common.liveliness through a real router: every token alive is in every answer, a token gone is in none."""

from __future__ import annotations

import pytest
import zenoh

from common.liveliness import alive_keys, is_alive
from tests.support import client_config, wait_until

TOKENS = [f"live/{n}/alive/driver" for n in range(1, 11)]


@pytest.mark.timeout(90)
def test_every_answer_holds_every_token_alive(router: str, zsession: zenoh.Session) -> None:
    # A bare liveliness query comes back short now and then (common/liveliness.py): answered by the
    # query alone, this test failed in 3 runs of 3.
    with zenoh.open(client_config(router)) as driver:
        tokens = [driver.liveliness().declare_token(t) for t in TOKENS]
        try:
            wait_until(lambda: is_alive(zsession, TOKENS[-1], timeout=1.0), 10.0, what="the tokens")
            short = [
                n
                for n in range(200)
                if alive_keys(zsession, "live/*/alive/driver", timeout=2.0) != set(TOKENS)
            ]
        finally:
            for t in tokens:
                t.undeclare()
    assert short == []


@pytest.mark.timeout(30)
def test_a_token_undeclared_is_not_alive(router: str, zsession: zenoh.Session) -> None:
    with zenoh.open(client_config(router)) as driver:
        kept = driver.liveliness().declare_token("gone/1/alive/driver")
        dropped = driver.liveliness().declare_token("gone/2/alive/driver")
        wait_until(lambda: is_alive(zsession, "gone/2/alive/driver", timeout=1.0), 10.0, what="token 2")
        dropped.undeclare()
        wait_until(
            lambda: not is_alive(zsession, "gone/2/alive/driver", timeout=1.0), 10.0, what="token 2 gone"
        )
        assert alive_keys(zsession, "gone/*/alive/driver", timeout=1.0) == {"gone/1/alive/driver"}
        kept.undeclare()
        # The undeclaration travels to the router as any message does; once it has arrived, no later
        # answer may bring the token back.
        wait_until(lambda: alive_keys(zsession, "gone/**", timeout=1.0) == set(), 10.0, what="token 1 gone")
        assert [alive_keys(zsession, "gone/**", timeout=1.0) for _ in range(20)] == [set()] * 20


@pytest.mark.timeout(120)
def test_a_token_undeclared_never_stays_alive_for_a_session_that_keeps_asking(
    router: str, zsession: zenoh.Session
) -> None:
    # The asking session's history can replay a token gone between two of its calls (common/liveliness.py):
    # with the history taken as true, this test failed 3 runs of 3 under load.
    with zenoh.open(client_config(router)) as driver:
        for n in range(300):
            key = f"ghost/{n}/alive/driver"
            token = driver.liveliness().declare_token(key)
            wait_until(lambda: is_alive(zsession, key, timeout=1.0), 10.0, what=f"token {n}")
            token.undeclare()
            wait_until(lambda: not is_alive(zsession, key, timeout=1.0), 5.0, what=f"token {n} gone")
