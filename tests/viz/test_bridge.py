"""The bridge over the Foxglove WebSocket protocol, against a real sim, driver and twin on loopback."""

from __future__ import annotations

import json

import pytest

from common import keys
from common.models import Pose
from tests.support import Collector, Processes, free_tcp_port, wait_for_port
from tests.twin.test_end_to_end import start_stack
from tests.viz.foxglove_ws import FoxgloveClient, protobuf_class

IDS = ("1", "2", "3")


@pytest.mark.timeout(90)
def test_three_drones_are_advertised_with_foxglove_schemas_and_their_poses_decode_to_the_twins(
    procs: Processes, router, zsession, tmp_path
):
    start_stack(procs, router, tmp_path, IDS)
    port = free_tcp_port()
    procs.service("services.viz", "--id", *IDS, "--zenoh", router, "--viz-port", str(port))
    wait_for_port(port, 20.0)
    twin_poses = {i: Collector(zsession, keys.twin_pose(i), Pose) for i in IDS}
    with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
        pose_topics = {f"/viz/{i}/pose" for i in IDS}
        wanted = pose_topics | {"/viz/tf", "/viz/scene", "/tello/1/state", "/tello/1/twin/pose"}
        adv = client.wait_for_topics(wanted, 40.0)
        assert client.server_info is not None and client.server_info["op"] == "serverInfo"
        assert {adv[t].schema_name for t in pose_topics} == {"foxglove.PoseInFrame"}
        assert adv["/viz/tf"].schema_name == "foxglove.FrameTransform"
        assert adv["/viz/scene"].schema_name == "foxglove.SceneUpdate"
        assert adv["/tello/1/state"].encoding == "json"
        assert "bat" in json.loads(adv["/tello/1/state"].schema)["properties"]
        client.subscribe([adv[t] for t in sorted(pose_topics)])
        got = client.pump(2.0)
    poses_in_frame = protobuf_class(adv["/viz/1/pose"])
    seen: dict[str, int] = {}
    for msg in got:
        drone = msg.topic.split("/")[2]
        fx = poses_in_frame.FromString(msg.data)
        t = fx.timestamp.seconds + fx.timestamp.nanos / 1e9
        [twin] = [p for p in twin_poses[drone].snapshot() if abs(p.t - t) < 1e-6]
        assert fx.frame_id == "world"
        p = fx.pose.position
        assert (p.x, p.y, p.z) == pytest.approx((twin.x, twin.y, twin.z), abs=1e-9)
        assert msg.log_time_ns == pytest.approx(twin.t * 1e9, abs=1000)
        seen[drone] = seen.get(drone, 0) + 1
    assert sorted(seen) == list(IDS) and min(seen.values()) >= 5  # 2 s of 10 Hz poses each
