"""The guard end to end: sim, twin and driver on one map; wind pushes a drone out of the fence."""

from __future__ import annotations

import json
from pathlib import Path

from common import keys
from common.models import Pose, SimFaults
from tests.support import Collector, Stack, wait_until

FENCE = {
    "type": "FeatureCollection",
    "features": [
        {
            "type": "Feature",
            "id": "area",
            "properties": {"kind": "fence", "ceiling": 2.5},  # no walls: a geofence in an open hall
            "geometry": {
                "type": "Polygon",
                "coordinates": [[[-2.0, -1.5], [3.0, -1.5], [3.0, 1.5], [-2.0, 1.5], [-2.0, -1.5]]],
            },
        },
        {
            "type": "Feature",
            "id": "crate",
            "properties": {"kind": "obstacle", "top": 1.5, "size": [0.6, 0.6]},
            "geometry": {"type": "Point", "coordinates": [1.5, 0.0]},
        },
        {
            "type": "Feature",
            "properties": {"kind": "start", "drone": "1"},
            "geometry": {"type": "Point", "coordinates": [0.0, 0.5]},
        },
    ],
}


def test_a_drone_blown_out_of_the_fence_hovers_then_lands_and_moves_into_obstacles_are_refused(
    procs, router, zsession, tmp_path: Path
) -> None:
    path = tmp_path / "hall.geojson"
    path.write_text(json.dumps(FENCE))
    stack = Stack.start(procs, router, session=zsession, tmp=tmp_path)
    sim = stack.start_sim("--map", str(path))
    assert sim.alive()
    stack.service("twin", "--map", str(path))
    poses = Collector(zsession, keys.twin_pose("1"), Pose)
    stack.start_driver("--map", str(path))
    wait_until(
        lambda: (p := poses.last()) is not None and p.fence_distance is not None, 15.0, what="twin pose"
    )
    stack.put("takeoff")
    wait_until(lambda: stack.has_event("1", type="answered", cmd="takeoff"), 15.0, what="takeoff answered")

    stack.put("forward 250")  # from y = 0.5 past the crate (y up to 0.3): inside the 0.3 m margin
    refused = stack.wait_event("1", 5.0, "refusal", type="rejected", cmd="forward 250")
    assert "obstacle crate" in (refused.reason or "")

    stack.fault(SimFaults(drift=(0.0, 0.4)))  # wind toward the fence at y = 1.5
    hover = stack.wait_event("1", 15.0, "guard hover", type="guard", action="hover")
    assert "outside the fence" in (hover.reason or "")
    land = stack.wait_event("1", 10.0, "guard land", type="guard", action="land")
    assert "outside the fence" in (land.reason or "")
    stack.fault(SimFaults(clear=True))
    wait_until(lambda: (p := poses.last()) is not None and p.z < 0.15, 15.0, what="drone landed")
