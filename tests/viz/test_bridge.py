"""The bridge over the Foxglove WebSocket protocol, against a real sim, driver and twin on loopback."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest

from common import keys
from common.models import Pose, RoutePoint, RrnRoute, VideoFrame
from common.session import put_msg
from common.video import Decoder
from tests.support import Collector, Processes, Stack, wait_for_port, wait_until
from tests.viz.foxglove_ws import FoxgloveClient, protobuf_class

IDS = ("1", "2", "3")


@pytest.mark.timeout(90)
def test_three_drones_are_advertised_with_foxglove_schemas_and_their_poses_decode_to_the_twins(
    procs: Processes, router, zsession, tmp_path
):
    stack = Stack.start(
        procs, router, ("sim", "driver", "twin", "viz"), IDS, {"sim": {"noise": True}}, tmp=tmp_path
    )
    port = stack.viz_port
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


@pytest.mark.timeout(90)
def test_a_streaming_drones_access_units_arrive_as_h264_compressed_video_on_its_own_channel(
    procs: Processes, router, zsession
):
    stack = Stack.start(procs, router, ids=["1", "2"], session=zsession)
    stack.start_sim("--camera-size", "160x120")
    stack.start_driver()
    stack.service("viz")
    port = stack.viz_port
    wait_for_port(port, 20.0)
    published = Collector(zsession, keys.video("2"), VideoFrame)
    stack.put("streamon", "2")
    stack.wait_event("2", 5.0, "streamon answered", type="answered", cmd="streamon", reply="ok")
    with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
        adv = client.wait_for_topics({"/viz/2/camera"}, 20.0)["/viz/2/camera"]
        assert adv.schema_name == "foxglove.CompressedVideo"
        client.subscribe([adv])
        got = client.pump(3.0)
        assert "/viz/1/camera" not in {c.topic for c in client.channels.values()}  # drone 1 never streamed
    video = protobuf_class(adv)
    frames = published.snapshot()
    units = []
    for msg in got:
        fx = video.FromString(msg.data)
        assert (fx.format, fx.frame_id) == ("h264", "2")
        t = fx.timestamp.seconds + fx.timestamp.nanos / 1e9
        # One message per access unit, as it was published: Annex-B, nothing re-encoded.
        [unit] = [f for f in frames if abs(f.recv_time - t) < 1e-6 and f.data == fx.data]
        units.append(unit)
    assert [u.seq for u in units] == sorted({u.seq for u in units})  # each once, in order
    assert len(units) >= 30  # 3 s of a 30 fps stream, with room for a loaded machine
    decoder = Decoder()
    pictures = [p for u in units for p in decoder.decode(u)]
    assert pictures and pictures[0].shape == (120, 160, 3)  # a key frame came, and it decodes


@pytest.mark.timeout(60)
def test_the_map_and_a_repeated_route_with_its_radius_are_drawn_in_the_scene(
    procs: Processes, router, zsession
):
    room = Path(__file__).parent / "room_with_wedge.geojson"
    stack = Stack.start(procs, router, ids=["1", "2"], config={"viz": {"map": str(room)}}, session=zsession)
    stack.service("viz")
    port = stack.viz_port
    wait_for_port(port, 20.0)
    points = [RoutePoint(x=0.0, y=0.0, z=0.8, yaw=0.0), RoutePoint(x=0.5, y=0.0, z=0.8, yaw=0.0)]
    with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
        scene = client.wait_for_topics({"/viz/scene"}, 20.0)["/viz/scene"]  # the map is sent at start
        client.subscribe([scene])
        update = protobuf_class(scene)
        entities: dict[str, Any] = {}

        def drawn(wanted: set[str]) -> bool:
            put_msg(
                zsession,
                keys.rrn_route("2"),
                RrnRoute(
                    id="2",
                    t=time.time(),
                    state="repeating",
                    route="lap",
                    points=points,
                    target=1,
                    validation_radius=0.3,
                ),
            )
            for msg in client.pump(0.5):
                entities.update({e.id: e for e in update.FromString(msg.data).entities})
            return wanted <= set(entities)

        map_ids = {
            "map/fence",
            "map/obstacle/pillar",
            "map/obstacle/table",
            "map/obstacle/wedge",
            "map/pad/pad-1",
        }
        wait_until(lambda: drawn(map_ids | {"2/route"}), 20, what="the map and drone 2's route in the scene")
    assert [p.x for p in entities["2/route"].lines[0].points] == [0.0, 0.5]
    [radius] = [s for s in entities["2/route"].spheres if s.size.x > 0.1]
    assert radius.pose.position.x == 0.5 and radius.size.x == pytest.approx(0.6)
    assert entities["map/obstacle/pillar"].cubes[0].pose.position.x == 2.5
