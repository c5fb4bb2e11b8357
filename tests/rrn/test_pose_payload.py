"""The twin's pose as the node hands it in (raw payloads, decoded when a decision needs them); no Zenoh."""

from __future__ import annotations

from pathlib import Path

from common import codec
from common.models import Event, FlightState
from services.rrn.config import RrnConfig
from services.rrn.drone import DroneRrn
from tests.rrn.helpers import write_route
from tests.support import messages


def pose_payload(t: float, x: float) -> bytes:
    return codec.to_msgpack(messages.pose("1", t, x=x, z=0.0, state=FlightState.STANDBY))


def drone(tmp_path: Path) -> tuple[DroneRrn, list[float]]:
    now = [1000.0]
    rrn = DroneRrn("1", RrnConfig(routes_dir=tmp_path), clock=lambda: now[0])
    write_route(rrn.store.path_of("l"))
    return rrn, now


def test_a_repeat_starts_from_the_latest_pose_payload(tmp_path: Path):
    rrn, now = drone(tmp_path)
    for k in range(5):
        rrn.on_pose_payload(pose_payload(now[0], x=0.05 * k))
    out = rrn.on_control(b"repeat l open")
    assert [c.sdk_text() for c in out.commands] == ["takeoff"] and rrn.repeating


def test_a_repeat_is_refused_without_any_pose(tmp_path: Path):
    rrn, _ = drone(tmp_path)
    rrn.on_control(b"repeat l open")
    assert not rrn.repeating
    assert "no pose" in (rrn.status().reason or "")


def test_a_pose_that_does_not_decode_leaves_the_last_one_that_did(tmp_path: Path):
    rrn, now = drone(tmp_path)
    rrn.on_pose_payload(pose_payload(now[0], x=0.0))
    rrn.on_control(b"record r")
    assert rrn.status().state == "recording"
    rrn.on_pose_payload(pose_payload(now[0], x=0.4))
    rrn.on_pose_payload(b"\xc1 not msgpack")
    rrn.on_event(Event(type="accepted", id="1", t=now[0], cmd="takeoff", source="teleop"))
    assert [p.x for p in rrn.route_view().points] == [0.0, 0.4]  # the step has the last pose that decoded


def test_a_far_pose_payload_makes_the_repeat_refuse(tmp_path: Path):
    rrn, now = drone(tmp_path)
    rrn.on_pose_payload(pose_payload(now[0], x=0.0))
    rrn.on_pose_payload(pose_payload(now[0], x=3.0))  # the latest is what counts: far from the route's start
    rrn.on_control(b"repeat l open")
    assert not rrn.repeating and rrn.status().state == "refused"
