"""`tello-cli mission run FILE | abort | status`: the fleet mission service (services/mission) from a shell.

`run` validates the file here first (a bad step fails before anything is sent), puts it on
tello/fleet/mission/control and prints the status that answers it: exit 0 once it runs (with
`--wait`, once it is done), 1 if it was refused or aborted, or no mission service answers (or, with
`--wait`, the service went away or restarted before the end).
"""

from __future__ import annotations

import queue
import sys
import time
from collections.abc import Callable

import zenoh

from common import codec, keys
from common.liveliness import alive_keys
from common.missionfile import Mission, run_payload
from common.models import MissionStatus
from common.session import put_bytes

ACTIONS = ("run", "abort", "status")
ANSWER_S = 5.0  # a mission service answers a run within this (refused or running)
SERVICE_CHECK_S = 2.0  # while waiting for the end, how often to look whether the service is still there
ENDS = ("done", "aborted", "refused")


def status_of(session: zenoh.Session, timeout: float = 2.0) -> MissionStatus | None:
    for reply in session.get(keys.mission_status(), timeout=timeout):
        if reply.ok is not None:
            return codec.decode(reply.ok.payload.to_bytes(), MissionStatus)
    return None


def mission_command(session: zenoh.Session, action: str, mission: Mission | None, wait: bool) -> int:
    before = status_of(session)
    if before is None:
        print(
            f"error: no mission service answers {keys.mission_status()} (is tello-mission running?)",
            file=sys.stderr,
        )
        return 1
    if action == "status":
        print(before.model_dump_json(), flush=True)
        return 0
    if action == "abort":
        put_bytes(session, keys.mission_control(), b"abort", zenoh.Encoding(codec.TEXT))
        return 0
    assert mission is not None
    if before.state == "running":
        # the service would refuse it too (and only log that): one mission flies the fleet at a time
        print(
            f"error: mission {before.name} is running ({before.step_name}); "
            "`tello-cli mission abort` it first",
            file=sys.stderr,
        )
        return 1
    statuses: queue.Queue[MissionStatus] = queue.Queue()
    sub = session.declare_subscriber(
        keys.mission_status(), lambda s: statuses.put(codec.decode(s.payload.to_bytes(), MissionStatus))
    )
    try:
        put_bytes(session, keys.mission_control(), run_payload(mission), zenoh.Encoding(codec.JSON))
        answer = _next(
            statuses, lambda s: s.run > before.run or (s.state == "refused" and s.t > before.t), ANSWER_S
        )
        if answer is None:
            print(f"error: no answer from the mission service within {ANSWER_S:g} s", file=sys.stderr)
            return 1
        print(answer.model_dump_json(), flush=True)
        if answer.state == "refused" or not wait:
            return 1 if answer.state == "refused" else 0
        end, why = _wait_end(session, statuses, answer.run)
        if end is None:
            print(f"error: mission {answer.name} (run {answer.run}): {why}", file=sys.stderr)
            return 1
        print(end.model_dump_json(), flush=True)
        return 0 if end.state == "done" else 1
    finally:
        sub.undeclare()


def _wait_end(
    session: zenoh.Session, statuses: queue.Queue[MissionStatus], run: int
) -> tuple[MissionStatus | None, str]:
    """The status that ends mission run `run`, or None and why it never will: the service restarted
    (its run counter began again) or went away (its liveliness tokens are gone)."""
    while True:
        status = _next(statuses, lambda s: s.run != run or s.state in ENDS, SERVICE_CHECK_S)
        if status is not None and status.run == run:
            return status, ""
        if status is not None:
            return None, f"the mission service restarted (it reports run {status.run}): this run is lost"
        if not alive_keys(session, keys.alive(keys.ANY, "mission"), SERVICE_CHECK_S):
            return (
                None,
                "the mission service went away (no tello/*/alive/mission): the drivers land the drones",
            )


def _next(
    statuses: queue.Queue[MissionStatus], match: Callable[[MissionStatus], bool], timeout: float | None
) -> MissionStatus | None:
    deadline = None if timeout is None else time.monotonic() + timeout
    while deadline is None or (left := deadline - time.monotonic()) > 0:
        try:
            status = statuses.get(timeout=None if deadline is None else left)
        except queue.Empty:
            return None
        if match(status):
            return status
    return None
