"""`tello-cli mission run --wait` ends when the mission service restarts or goes away, not never."""

from __future__ import annotations

import queue
import time

import pytest
import zenoh

from common import keys
from common.missioncli import _wait_end
from common.models import MissionStatus


def status(run: int, state: str = "running") -> MissionStatus:
    return MissionStatus(t=time.time(), state=state, name="m", run=run)  # type: ignore[arg-type]


@pytest.mark.timeout(30)
def test_the_wait_ends_with_the_runs_end_or_when_the_service_restarts_or_goes(
    zsession: zenoh.Session,
) -> None:
    token = zsession.liveliness().declare_token(keys.alive("1", "mission"))
    try:
        statuses: queue.Queue[MissionStatus] = queue.Queue()
        for s in (status(3), status(3, "done")):
            statuses.put(s)
        end, _ = _wait_end(zsession, statuses, 3)
        assert end is not None and end.state == "done"

        statuses.put(status(0, "idle"))  # a restarted service counts its runs from 0 again
        end, why = _wait_end(zsession, statuses, 3)
        assert end is None and "restarted" in why
    finally:
        token.undeclare()
    end, why = _wait_end(zsession, queue.Queue(), 3)  # nothing comes, and no service is there
    assert end is None and "went away" in why
