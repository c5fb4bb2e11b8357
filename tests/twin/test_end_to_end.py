"""The whole chain on loopback: router, simulated Tello, driver, twin, each its own process."""

from __future__ import annotations

import json

import pytest
import zenoh

from common import keys
from common.models import Event, FlightState, Pose, SimTruth
from tests.support import ROOT, Collector, Processes, Stack, get_one, truth_now, wait_until

pytestmark = pytest.mark.skipif(
    not (ROOT / "services" / "driver" / "__main__.py").exists()
    or not (ROOT / "services" / "sim" / "__main__.py").exists(),
    reason="needs services/sim and services/driver",
)


def start_stack(procs: Processes, router: str, tmp_path, ids: tuple[str, ...]) -> Stack:
    """Sim (with its sensor noise, which the twin has to cope with), driver and twin, as run_all.sh starts them."""
    return Stack.start(
        procs, router, ("sim", "driver", "twin"), ids, config={"sim": {"noise": True}}, tmp=tmp_path
    )


def fresh_pose(session: zenoh.Session, drone_id: str) -> Pose | None:
    poses = get_one(session, keys.twin_pose(drone_id), Pose, timeout=1.0)
    return poses[0] if poses and not poses[0].stale else None


@pytest.mark.timeout(90)
def test_takeoff_pose_query_and_stale_on_a_stopped_state_stream(procs, router, zsession, tmp_path):
    start_stack(procs, router, tmp_path, ("1",))
    wait_until(lambda: fresh_pose(zsession, "1"), 30.0, interval=0.2, what="a fresh twin pose")
    truth = Collector(zsession, keys.sim_truth("1"), SimTruth)
    events = Collector(zsession, keys.events("1"), Event)
    zsession.put(keys.cmd("1"), b"takeoff")
    events.wait_for(lambda e: e.type == "answered" and e.cmd == "takeoff", 20.0, "takeoff answered")

    def hovering() -> tuple[zenoh.Reply, Pose] | None:
        # The twin follows the driver's state frames, ten a second: those after the answer settle it.
        [reply] = list(zsession.get(keys.twin_pose("1"), timeout=3.0))
        pose = Pose.model_validate(json.loads(reply.ok.payload.to_bytes()))
        settled = pose.z == pytest.approx(0.8, abs=0.05) and pose.flight_state is FlightState.HOVERING
        return (reply, pose) if settled and not pose.stale else None

    reply, _ = wait_until(hovering, 5.0, interval=0.1, what="the twin hovering after the takeoff")
    assert str(reply.ok.key_expr) == "tello/1/twin/pose"

    zsession.put(keys.cmd("1"), b"forward 50")
    events.wait_for(lambda e: e.type == "answered" and e.cmd == "forward 50", 20.0, "forward answered")
    [pose] = wait_until(
        lambda: (
            (p := get_one(zsession, keys.twin_pose("1"), Pose))
            and p[0].x == pytest.approx(0.5, abs=0.08)
            and p
        ),
        5.0,
        interval=0.1,
        what="the twin 0.5 m forward",
    )
    last = truth_now(truth)  # the last one received may be from before the answer
    assert abs(pose.x - last.x) < 0.05 and abs(pose.y - last.y) < 0.05

    poses = Collector(zsession, keys.twin_pose("1"), Pose)
    poses.wait_for(lambda p: not p.stale, 2.0, "a fresh pose on the stream")
    zsession.put(keys.sim_faults("1"), json.dumps({"state_stream": False}).encode())
    stale = events.wait_for(lambda e: e.type == "stale", 5.0, "stale event")
    last_fresh = max(
        p.t for p in poses.snapshot() if not p.stale
    )  # the driver's receive time of the last frame
    assert 0.5 <= stale.t - last_fresh <= 0.5 + 0.1 + 0.25  # the threshold, plus at most one check period
    [pose] = get_one(zsession, keys.twin_pose("1"), Pose)
    assert pose.stale and pose.flight_state is FlightState.UNKNOWN

    zsession.put(keys.sim_faults("1"), json.dumps({"state_stream": True}).encode())
    events.wait_for(lambda e: e.type == "fresh", 5.0, "fresh event")
    wait_until(lambda: fresh_pose(zsession, "1"), 5.0, interval=0.1, what="a fresh pose again")
    zsession.put(keys.cmd("1"), b"land")
    events.wait_for(
        lambda e: e.type == "recording" and e.action == "stop", 20.0, "the flight's recording closed"
    )


@pytest.mark.timeout(90)
def test_three_drones_one_twin_process_three_replies(procs, router, zsession, tmp_path):
    start_stack(procs, router, tmp_path, ("1", "2", "3"))
    wait_until(
        lambda: all(fresh_pose(zsession, i) for i in ("1", "2", "3")),
        30.0,
        interval=0.2,
        what="fresh poses of three drones",
    )
    replies = [r for r in zsession.get("tello/*/twin/pose", timeout=3.0) if r.ok is not None]
    assert sorted(str(r.ok.key_expr) for r in replies) == [
        "tello/1/twin/pose",
        "tello/2/twin/pose",
        "tello/3/twin/pose",
    ]
    assert all(
        Pose.model_validate(json.loads(r.ok.payload.to_bytes())).flight_state is FlightState.STANDBY
        for r in replies
    )
