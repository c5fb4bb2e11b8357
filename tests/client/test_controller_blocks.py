"""`with` blocks on a drone nest: the controller token stays until the outermost block ends."""

from __future__ import annotations

import pytest
import zenoh

from common import keys
from common.liveliness import alive_keys
from tello_twin import Connection, Drone, Fleet
from tests.support import wait_until


def controllers(session: zenoh.Session, drone_id: str) -> set[str]:
    return alive_keys(session, keys.alive_control_all(drone_id), timeout=2.0)


@pytest.mark.timeout(60)
def test_an_inner_block_on_a_held_drone_leaves_its_token_held(router: str, zsession: zenoh.Session) -> None:
    conn = Connection(router)
    try:
        with Fleet(["4", "5"], connection=conn) as fleet:
            with fleet["4"] as d:
                with d:
                    pass
                wait_until(lambda: len(controllers(zsession, "4")) == 1, 10.0, what="drone 4's token")
            # Had the inner blocks released it, the driver's deadman would land drone 4 now.
            assert len(controllers(zsession, "4")) == 1 and len(controllers(zsession, "5")) == 1
        wait_until(lambda: not controllers(zsession, "4"), 10.0, what="drone 4's token gone with the fleet")
        assert not controllers(zsession, "5")

        drone = Drone("6", connection=conn)
        with drone:
            pass
        drone.close()  # a close outside any block releases at once, as before
        with drone:
            wait_until(lambda: len(controllers(zsession, "6")) == 1, 10.0, what="drone 6's token again")
        wait_until(lambda: not controllers(zsession, "6"), 10.0, what="drone 6's token released")
    finally:
        conn.close()
