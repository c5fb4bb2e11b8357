"""The bridge's pure core: payloads in, Foxglove messages out."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from foxglove.messages import CompressedVideo, FrameTransform, Log, LogLevel, PoseInFrame, SceneUpdate

from common.models import Event, FlightState, Pose, RoutePoint, RrnRoute, VideoFrame
from common.worldmap import PAD_SIDE_M, load_map
from services.viz.mapscene import map_scene
from services.viz.scene import (
    LOG_TOPIC,
    SCENE_TOPIC,
    TF_TOPIC,
    FleetScene,
    JsonMessage,
    camera_topic,
    pose_topic,
)
from tests.support import messages
from tests.viz.foxglove_ws import decoded

ROOM = Path(__file__).parent / "room_with_wedge.geojson"


def pose(t: float, x: float = 1.0, yaw: float = 90.0) -> Pose:
    return messages.pose("7", t, x=x, y=2.0, yaw=yaw, vx=0.1)


def by_topic(pubs):
    return {p.topic: p for p in pubs}


def test_a_pose_becomes_a_transform_from_world_and_a_pose_in_world_at_its_own_time():
    pubs = by_topic(FleetScene().on_pose(pose(100.25)))
    tf = pubs[TF_TOPIC]
    assert isinstance(tf.message, FrameTransform) and tf.log_time_ns == 100_250_000_000
    got = decoded(tf.message)
    assert (got.parent_frame_id, got.child_frame_id) == ("world", "7")
    assert (got.translation.x, got.translation.y, got.translation.z) == (1.0, 2.0, 0.8)
    assert isinstance(pubs[pose_topic("7")].message, PoseInFrame)
    mirror = pubs["/tello/7/twin/pose"].message
    assert isinstance(mirror, JsonMessage) and mirror.data["flight_state"] == "Hovering"


def test_the_scene_with_the_trail_is_throttled_but_every_pose_is_forwarded():
    scene = FleetScene(trail_points=3, scene_hz=2.0)
    topics = [[p.topic for p in scene.on_pose(pose(100.0 + i * 0.1, x=i))] for i in range(10)]
    assert all(TF_TOPIC in t for t in topics)
    assert [i for i, t in enumerate(topics) if SCENE_TOPIC in t] == [0, 5]


def test_the_trail_keeps_the_last_points():
    scene = FleetScene(trail_points=3, scene_hz=100.0)
    for i in range(5):
        pubs = by_topic(scene.on_pose(pose(100.0 + i, x=float(i))))
    update = pubs[SCENE_TOPIC].message
    assert isinstance(update, SceneUpdate)
    [trail] = [e for e in decoded(update).entities if e.id == "7/trail"]
    assert [p.x for p in trail.lines[0].points] == [2.0, 3.0, 4.0]
    assert trail.frame_id == "world"


def test_a_failsafe_event_is_an_error_log_line_naming_the_drone():
    pubs = by_topic(
        FleetScene().on_event(Event(type="failsafe", id="7", t=5.0, action="land", reason="link"))
    )
    assert isinstance(pubs[LOG_TOPIC].message, Log)
    log = decoded(pubs[LOG_TOPIC].message)
    assert pubs[LOG_TOPIC].log_time_ns == 5_000_000_000
    assert "/tello/7/events" in pubs
    assert log.level == LogLevel.Error.value and log.name == "7"
    assert log.message == "failsafe reason=link action=land"


def test_yaw_is_a_rotation_about_z():
    from services.viz.scene import yaw_quaternion

    q = decoded(FrameTransform(rotation=yaw_quaternion(90.0))).rotation
    assert math.isclose(q.z, math.sqrt(0.5)) and math.isclose(q.w, math.sqrt(0.5))


def test_an_access_unit_is_one_h264_compressed_video_message_on_its_drones_camera_topic():
    data = b"\x00\x00\x00\x01\x67sps\x00\x00\x00\x01\x68pps\x00\x00\x00\x01\x65idr"
    [pub] = FleetScene().on_video(VideoFrame(id="7", seq=3, recv_time=12.5, key=True, data=data))
    assert pub.topic == camera_topic("7") == "/viz/7/camera" and pub.log_time_ns == 12_500_000_000
    assert isinstance(pub.message, CompressedVideo)
    got = decoded(pub.message)
    assert (got.format, got.frame_id, got.data) == ("h264", "7", data)  # the access unit unchanged
    assert got.timestamp.seconds == 12 and got.timestamp.nanos == 500_000_000


def route(points: list[tuple[float, float, float]], target: int | None) -> RrnRoute:
    return RrnRoute(
        id="7",
        t=50.0,
        state="repeating" if target is not None else "recording",
        route="lap",
        points=[RoutePoint(x=x, y=y, z=z, yaw=0.0) for x, y, z in points],
        target=target,
        validation_radius=0.3,
    )


def test_a_repeated_route_is_a_line_with_the_validation_radius_around_its_target():
    pubs = by_topic(FleetScene().on_route(route([(0, 0, 0.8), (0.5, 0, 0.8), (0.5, -0.5, 0.8)], target=1)))
    assert pubs[SCENE_TOPIC].log_time_ns == 50_000_000_000 and "/tello/7/rrn/route" in pubs
    [entity] = decoded(pubs[SCENE_TOPIC].message).entities
    assert (entity.id, entity.frame_id) == ("7/route", "world")
    assert [(p.x, p.y, p.z) for p in entity.lines[0].points] == [(0, 0, 0.8), (0.5, 0, 0.8), (0.5, -0.5, 0.8)]
    [radius] = [s for s in entity.spheres if s.size.x > 0.1]
    assert (radius.pose.position.x, radius.pose.position.y) == (0.5, 0.0)
    assert radius.size.x == radius.size.y == radius.size.z == pytest.approx(0.6)  # the diameter


def test_a_recording_has_its_line_and_no_radius_and_an_idle_rrn_deletes_the_drawing():
    scene = FleetScene()
    [entity] = decoded(
        by_topic(scene.on_route(route([(0, 0, 0.8), (1, 0, 0.8)], None)))[SCENE_TOPIC].message
    ).entities
    assert len(entity.lines[0].points) == 2 and all(s.size.x < 0.1 for s in entity.spheres)
    update = decoded(by_topic(scene.on_route(route([], None)))[SCENE_TOPIC].message)
    assert not update.entities and [d.id for d in update.deletions] == ["7/route"]


def test_the_map_is_drawn_fence_obstacles_and_pads_where_the_file_puts_them():
    worldmap = load_map(ROOM)
    entities = {e.id: e for e in decoded(map_scene(worldmap, 10.0)).entities}
    assert set(entities) == {
        "map/fence",
        "map/obstacle/pillar",
        "map/obstacle/table",
        "map/obstacle/wedge",
        "map/pad/pad-1",
    }
    fence = entities["map/fence"]
    floor, ceiling, edges = fence.lines
    assert {(p.x, p.y) for p in floor.points} == {(-1, -3), (5, -3), (5, 3), (-1, 3)}
    assert {p.z for p in floor.points} == {0.0} and {p.z for p in ceiling.points} == {2.5}
    assert len(edges.points) == 8  # one vertical edge per corner
    [pillar] = entities["map/obstacle/pillar"].cubes
    assert (pillar.pose.position.x, pillar.pose.position.y, pillar.pose.position.z) == (2.5, 0.0, 1.25)
    assert (pillar.size.x, pillar.size.y, pillar.size.z) == pytest.approx((0.6, 0.6, 2.5))
    [table] = entities["map/obstacle/table"].cubes  # an axis-aligned rectangle is a cube too
    assert (table.pose.position.x, table.pose.position.z, table.size.z) == pytest.approx((3.75, 0.375, 0.75))
    wedge = entities["map/obstacle/wedge"]  # a triangle: a prism of triangles
    assert not wedge.cubes
    tris = wedge.triangles[0].points
    assert len(tris) == 3 * (2 * 1 + 2 * 3)  # top and bottom, two per side
    assert {(p.x, p.y) for p in tris} == {(0.5, -2.0), (1.5, -2.0), (1.0, -1.2)}
    assert {p.z for p in tris} == {0.2, 1.0}
    [pad] = entities["map/pad/pad-1"].cubes
    assert (pad.pose.position.x, pad.pose.position.y, pad.size.x) == (1.0, 0.0, PAD_SIDE_M)
    assert entities["map/pad/pad-1"].texts[0].text == "m1"


def test_the_body_turns_grey_at_the_first_stale_pose_whatever_the_throttle():
    def body(pubs):  # type: ignore[no-untyped-def]
        update = by_topic(pubs).get(SCENE_TOPIC)
        assert update is not None, "no scene update"
        return next(e for e in decoded(update.message).entities if e.id.endswith("/body"))

    scene = FleetScene(scene_hz=2.0)
    live = body(scene.on_pose(pose(100.0)))
    for i in range(1, 4):
        scene.on_pose(pose(100.0 + i * 0.1))
    # The twin's one stale pose carries the last frame's time: 0.3 s after the last drawing, inside 1/2 Hz.
    stale = messages.pose("7", 100.3, x=1.0, y=2.0, yaw=90.0, state=FlightState.UNKNOWN, stale=True)
    assert body(scene.on_pose(stale)).cubes[0].color != live.cubes[0].color
