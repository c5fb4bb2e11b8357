"""The twin process against a real router, fed state frames published by the test (no sim, no driver)."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from common import keys
from common.models import Event, FlightState, Pose
from common.session import put_msg
from services.twin.models import TrajectoryReply, TwinState
from services.twin.recording import load_trajectory
from tests.support import Collector, Proc, Processes, Stack, get_one, wait_alive, wait_until
from tests.twin.frames import frame

AIR = dict(h=80, tof=90, baro=100.8)  # frames of a drone in the air


def start_twin(procs: Processes, router: str, tmp_path: Path, *ids: str) -> Proc:
    """The twin for drones `ids` as run_all.sh starts it, recording under tmp_path/recordings."""
    return Stack.start(procs, router, ("twin",), ids, tmp=tmp_path).running["twin"]


def publish(
    session: zenoh.Session, drone_id: str, n: int, start: int = 0, period: float = 0.02, **fields: object
) -> None:
    """n frames, stamped 100 ms apart (the twin integrates over receive times), sent faster than real time."""
    base = time.time()
    for k in range(start, start + n):
        f = frame(0.0, k, drone_id=drone_id, **fields).model_copy(
            update={"recv_time": base + (k - start) * 0.1}
        )
        put_msg(session, keys.state(drone_id), f)
        time.sleep(period)


@pytest.mark.timeout(40)
def test_pose_is_published_on_every_frame_and_answers_json_or_msgpack(procs, router, zsession, tmp_path):
    start_twin(procs, router, tmp_path, "1")
    wait_alive(zsession, ["1"], "twin", timeout=15.0)
    poses = Collector(zsession, keys.twin_pose("1"), Pose)
    publish(zsession, "1", 11, vgx=5, **AIR)
    last = poses.wait_for(lambda p: p.seq == 10, 5.0, "pose of frame 10")
    assert len(poses.snapshot()) == 11
    assert last.x == pytest.approx(0.5, abs=0.01) and last.battery == 90 and not last.stale

    [reply] = list(zsession.get(keys.twin_pose("1"), timeout=3.0))
    assert str(reply.ok.key_expr) == "tello/1/twin/pose"
    assert str(reply.ok.encoding).startswith("application/json")
    assert Pose.model_validate(json.loads(reply.ok.payload.to_bytes())).seq == 10
    [reply] = list(zsession.get(keys.twin_pose("1") + "?format=msgpack", timeout=3.0))
    assert msgpack.unpackb(reply.ok.payload.to_bytes())["seq"] == 10


@pytest.mark.timeout(40)
def test_wildcard_queries_get_one_reply_per_drone_on_its_own_key(procs, router, zsession, tmp_path):
    start_twin(procs, router, tmp_path, "1", "2", "3")
    wait_alive(zsession, ["3"], "twin", timeout=15.0)
    for i in ("1", "2", "3"):
        publish(zsession, i, 2, period=0.01)
    replies = list(zsession.get("tello/*/twin/pose", timeout=3.0))
    assert sorted(str(r.ok.key_expr) for r in replies) == [f"tello/{i}/twin/pose" for i in ("1", "2", "3")]
    # The frames just put are taken in on the twin's intake thread, the queries on another: wait for them.
    states = wait_until(
        lambda: (
            (got := get_one(zsession, "tello/*/twin/state", TwinState))
            and all(s.last_frame is not None for s in got)
            and got
        ),
        5.0,
        what="every drone's frames taken in",
    )
    assert sorted(s.id for s in states) == ["1", "2", "3"]
    assert all(s.last_frame is not None and s.templ == 60 and s.temph == 62 for s in states)
    assert len(get_one(zsession, "tello/2/twin/pose", Pose)) == 1


@pytest.mark.timeout(40)
def test_no_frames_for_longer_than_the_threshold_is_stale_and_frames_bring_it_back(
    procs, router, zsession, tmp_path
):
    start_twin(procs, router, tmp_path, "1")
    wait_alive(zsession, ["1"], "twin", timeout=15.0)
    events = Collector(zsession, keys.events("1"), Event)
    poses = Collector(zsession, keys.twin_pose("1"), Pose)
    publish(zsession, "1", 10, period=0.1)
    stale = events.wait_for(lambda e: e.type == "stale", 3.0, "stale event")
    last_fresh = max(p.t for p in poses.snapshot() if not p.stale)
    # From the last frame to the twin's verdict: the threshold, plus at most one check period (and scheduling).
    assert 0.45 <= stale.t - last_fresh <= 0.5 + 0.1 + 0.25
    assert stale.id == "1"
    stale_pose = poses.wait_for(lambda p: p.stale, 2.0, "stale pose")
    assert stale_pose.flight_state is FlightState.UNKNOWN
    [answer] = get_one(zsession, keys.twin_pose("1"), Pose)
    assert answer.stale
    publish(zsession, "1", 3, start=10)
    events.wait_for(lambda e: e.type == "fresh", 3.0, "fresh event")
    # The fresh pose is put before the event, but the test's two subscribers run on threads of their own.
    wait_until(lambda: not poses.last().stale, 2.0, what="a fresh pose")
    assert [e.type for e in events.snapshot()] == ["stale", "fresh"]


@pytest.mark.timeout(40)
def test_explicit_recording_is_queryable_and_closed_on_sigterm(procs, router, zsession, tmp_path):
    twin = start_twin(procs, router, tmp_path, "1")
    wait_alive(zsession, ["1"], "twin", timeout=15.0)
    events = Collector(zsession, keys.events("1"), Event)
    zsession.put(keys.twin_record("1"), b"start")
    events.wait_for(lambda e: e.type == "recording" and e.action == "start", 3.0, "recording start")
    publish(zsession, "1", 12, vgx=3, **AIR)
    wait_until(
        lambda: len(get_one(zsession, keys.twin_trajectory("1"), TrajectoryReply)[0].points) == 12,
        5.0,
        what="12 recorded points",
    )
    [tail] = get_one(zsession, keys.twin_trajectory("1") + "?last=3", TrajectoryReply)
    assert tail.active and [round(p.vx, 2) for p in tail.points] == [0.3, 0.3, 0.3]
    [bad] = list(zsession.get(keys.twin_trajectory("1") + "?last=many", timeout=3.0))
    assert bad.err is not None and b"last must be an integer" in bad.err.payload.to_bytes()
    twin.signal(signal.SIGTERM)
    assert twin.popen.wait(10) == 0
    [file] = (tmp_path / "recordings" / "1").glob("*-trajectory.csv")
    assert len(load_trajectory(file)) == 12
    assert file == Path(tail.file)


@pytest.mark.timeout(40)
def test_a_fleet_is_served_by_wildcard_declarations_one_reply_each(procs, router, zsession, tmp_path):
    twin = start_twin(procs, router, tmp_path, *(str(n) for n in range(1, 21)))
    wait_alive(zsession, ["20"], "twin", timeout=15.0)
    poses = Collector(zsession, "tello/*/twin/pose", Pose)
    for _ in range(5):  # camera frames come with the fleet's one subscription; they are dropped unread
        zsession.put(keys.video("7"), b"\x00\x00\x00\x01" + bytes(2000))
    publish(zsession, "7", 3, vgx=5, **AIR)
    poses.wait_for(lambda p: p.seq == 2, 5.0, "pose of drone 7")
    assert {p.id for p in poses.snapshot()} == {"7"}
    assert len(get_one(zsession, "tello/*/twin/pose", Pose)) == 20
    [seven] = get_one(zsession, keys.twin_pose("7"), Pose)
    assert seven.id == "7" and seven.seq == 2
    assert get_one(zsession, "tello/21/twin/pose", Pose, timeout=1.0) == []
    assert "WARNING" not in twin.log() and "ERROR" not in twin.log(), twin.log()[-2000:]


def test_a_bad_config_ends_in_one_line(procs, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[twin]\nstale_after_s = -1\nvelocity_units = 'dm/s'\n")
    proc = procs.service("services.twin", "--config", str(cfg), "--zenoh", "tcp/127.0.0.1:9")
    assert proc.popen.wait(20) == 2
    out = proc.log().strip().splitlines()
    assert (
        len(out) == 1
        and out[0].startswith("error: ")
        and "stale_after_s" in out[0]
        and "velocity_units" in out[0]
    )
