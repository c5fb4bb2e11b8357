"""With a map, the twin starts each drone at its start point and publishes fence and obstacle distances."""

from __future__ import annotations

from pathlib import Path

import pytest

from common import codec
from common.models import Pose
from common.worldmap import load_map
from services.twin.config import TwinConfig
from services.twin.twin import DroneTwin
from tests.twin.frames import T0, frame

ROOM = load_map(Path(__file__).resolve().parents[2] / "deploy" / "room.geojson")


def test_pose_carries_distances_to_fence_and_nearest_obstacle_from_the_start_point() -> None:
    clock = [T0]
    twin = DroneTwin("1", TwinConfig(), None, wall=lambda: clock[0], mono=lambda: clock[0], worldmap=ROOM)
    poses: list[Pose] = []
    for k in range(30):  # 3 s forward at 5 dm/s: from (0, 1) to about (1.5, 1)
        clock[0] = T0 + k * 0.1
        pose, _ = twin.on_frame(frame(k * 0.1, k, vgx=5, h=100, tof=110))
        poses.append(pose)
    first, last = poses[0], poses[-1]
    assert (first.x, first.y) == pytest.approx((0.0, 1.0), abs=0.01)
    assert first.fence_distance == pytest.approx(1.0, abs=0.02)  # the wall behind, x = -1
    assert last.obstacle == "pillar"
    assert last.obstacle_distance == pytest.approx(
        ROOM.whereabouts((last.x, last.y, last.z)).obstacle, abs=1e-3
    )
    assert last.obstacle_distance < first.obstacle_distance  # closer to the pillar after flying forward


def test_without_a_map_the_pose_has_no_distances_and_old_poses_decode() -> None:
    twin = DroneTwin("1", TwinConfig(), None, wall=lambda: T0, mono=lambda: T0)
    pose, _ = twin.on_frame(frame(0.0, 0, h=100))
    assert pose.fence_distance is None and pose.obstacle_distance is None and pose.obstacle is None
    old = {
        k: v
        for k, v in pose.model_dump().items()
        if k not in ("fence_distance", "obstacle_distance", "obstacle")
    }
    assert codec.decode(codec.to_msgpack(Pose.model_validate(old)), Pose).fence_distance is None
