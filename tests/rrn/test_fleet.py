"""One control message repeats one drone's route on several drones, each from where it stands."""

from __future__ import annotations

from pathlib import Path

import pytest

from common import codec
from common.models import Event, FlightState, Pose
from services.rrn.config import RrnConfig
from services.rrn.control import Control, parse_control
from services.rrn.drone import DroneRrn
from services.rrn.fleet import FleetRrn
from services.rrn.frames import moved_to
from services.rrn.route import Pose4
from tests.rrn.helpers import L_END, L_ROUTE, write_route
from tests.support import messages

AIR_ROUTE = [
    (0.0, "forward 50", Pose4(0.0, 0.0, 0.8, 0.0)),
    (3.0, "cw 90", Pose4(0.5, 0.0, 0.8, 0.0)),
    (6.0, "forward 50", Pose4(0.5, 0.0, 0.8, -90.0)),
]


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def twin(drone_id: str, t: float, x: float, y: float, z: float, yaw: float) -> Pose:
    return messages.pose(drone_id, t, x=x, y=y, z=z, yaw=yaw)


def test_a_moved_route_starts_at_the_new_pose_and_keeps_its_shape_turned_with_it(tmp_path: Path):
    route = write_route(tmp_path / "l.csv", L_ROUTE, L_END)
    moved = moved_to(route, Pose4(2.0, 1.0, 0.5, 90.0))
    assert moved.start == Pose4(2.0, 1.0, 0.5, 90.0)
    # Recorded: 0.5 m forward (+x), then a right turn and 0.5 m to -y. Turned by +90 deg: +y, then +x.
    end = moved.end
    assert end is not None
    assert (end.x, end.y, end.z, end.yaw) == pytest.approx((2.5, 1.5, 1.3, 0.0))
    second = moved.steps[2].pose
    assert (second.x, second.y, second.yaw) == pytest.approx((2.0, 1.5, 90.0))
    assert [s.command for s in moved.steps] == [s.command for s in route.steps]  # body-frame commands


@pytest.mark.parametrize(
    "payload, on",
    [
        (b"repeat lap on 2 3", ("2", "3")),
        (b"repeat lap closed on 3 2 3", ("3", "2")),
        (b"repeat on 1", ("1",)),
        (b'{"action": "repeat", "route": "lap", "on": ["2", "3"]}', ("2", "3")),
    ],
)
def test_repeat_on_names_the_drones(payload: bytes, on: tuple[str, ...]):
    control = parse_control(payload)
    assert control.action == "repeat" and control.on == on
    assert control.route in ("lap", "last")


def fleet_of(tmp_path: Path, ids: list[str]) -> tuple[FleetRrn, Clock]:
    write_route(tmp_path / "1" / "lap.csv", AIR_ROUTE, Pose4(0.5, -0.5, 0.8, -90.0), start_state="air")
    clock = Clock()
    cfg = RrnConfig(routes_dir=tmp_path)
    return FleetRrn([DroneRrn(i, cfg, clock) for i in ids]), clock


def test_one_message_starts_the_route_on_every_drone_named_each_from_its_own_pose(tmp_path: Path):
    fleet, clock = fleet_of(tmp_path, ["1", "2", "3"])
    stands = {"2": (3.0, 0.0, 1.0, 0.0), "3": (0.0, -2.0, 0.8, 180.0)}
    for i, (x, y, z, yaw) in stands.items():
        fleet.drones[i].on_pose_payload(codec.to_msgpack(twin(i, clock.now, x, y, z, yaw)))
    out = fleet.on_control("1", b"repeat lap closed on 2 3 9")
    assert set(out) == {"1", "2", "3"}
    [refused] = out["1"].events
    assert refused.action == "refused" and "9" in (refused.reason or "")
    assert fleet.drones["1"].status().state == "idle"  # drone 1 was not named: it stays as it was
    for i in ("2", "3"):
        assert [e.action for e in out[i].events][:1] == ["started"]
        assert all(c.token is not None and c.token.startswith(f"rrn-{i}-") for c in out[i].commands)
        assert fleet.drones[i].status().state == "repeating"
    view2 = fleet.drones["2"].route_view()
    flat = [v for p in view2.points for v in (p.x, p.y, p.z)]
    assert flat == pytest.approx([3, 0, 1, 3, 0, 1, 3.5, 0, 1, 3.5, 0, 1, 3.5, -0.5, 1])  # 0.2 m higher
    view3 = fleet.drones["3"].route_view()  # facing -x: its forward is -x, its right is +y
    assert (view3.points[-1].x, view3.points[-1].y) == pytest.approx((-0.5, -1.5))
    assert view2.validation_radius == 0.3 and view2.target is not None


def test_each_drone_of_a_fleet_repeat_aborts_alone(tmp_path: Path):
    fleet, clock = fleet_of(tmp_path, ["1", "2"])
    for i, x in (("1", 0.0), ("2", 2.0)):
        fleet.drones[i].on_pose_payload(codec.to_msgpack(twin(i, clock.now, x, 0.0, 0.8, 0.0)))
    fleet.on_control("1", b"repeat lap on 1 2")
    out = fleet.on_control("2", b"abort")
    assert list(out) == ["2"]
    assert [c.cmd for c in out["2"].commands] == ["stop"]
    assert fleet.drones["2"].status().state == "aborted"
    assert fleet.drones["1"].status().state == "repeating"
    assert fleet.drones["2"].route_view().points == []  # nothing left to draw


def test_a_fleet_repeat_of_a_missing_route_is_refused_and_nothing_flies(tmp_path: Path):
    fleet, clock = fleet_of(tmp_path, ["1", "2"])
    fleet.drones["2"].on_pose_payload(codec.to_msgpack(twin("2", clock.now, 0.0, 0.0, 0.8, 0.0)))
    out = fleet.on_control("1", b"repeat nope on 2")
    assert list(out) == ["1"] and not out["1"].commands
    assert "no route 'nope'" in (out["1"].events[0].reason or "")
    assert fleet.drones["2"].status().state == "idle"


def test_a_drone_on_the_ground_cannot_repeat_a_route_that_starts_in_the_air(tmp_path: Path):
    fleet, clock = fleet_of(tmp_path, ["1", "2"])
    fleet.drones["2"].on_pose_payload(
        codec.to_msgpack(
            twin("2", clock.now, 0.0, 0.0, 0.0, 0.0).model_copy(update={"flight_state": FlightState.STANDBY})
        )
    )
    out = fleet.on_control("1", b"repeat lap on 2")
    assert not out["2"].commands and fleet.drones["2"].status().state == "refused"
    assert "starts on the air" in (fleet.drones["2"].status().reason or "")


def test_a_single_drone_control_is_that_drones_own(tmp_path: Path):
    fleet, _ = fleet_of(tmp_path, ["1", "2"])
    assert set(fleet.on_control("2", b"record")) == {"2"}
    assert fleet.on_control("1", b"jump")["1"].events[0].action == "rejected"
    assert parse_control(b"repeat lap") == Control("repeat", "lap")


def test_a_recording_shows_the_poses_recorded_so_far_and_an_idle_drone_none(tmp_path: Path):
    clock = Clock()
    rrn = DroneRrn("1", RrnConfig(routes_dir=tmp_path), clock)
    rrn.on_pose_payload(codec.to_msgpack(twin("1", clock.now, 1.0, 2.0, 0.8, 0.0)))
    assert rrn.route_view().points == []
    rrn.on_control(b"record lap")
    rrn.on_pose_payload(codec.to_msgpack(twin("1", clock.now, 1.5, 2.0, 0.8, 0.0)))
    rrn.on_event(Event(type="accepted", id="1", t=clock.now, cmd="forward 50", source="pilot", token="p1"))
    rrn.on_event(Event(type="accepted", id="1", t=clock.now, cmd="battery?", source="pilot", token="p2"))
    view = rrn.route_view()
    assert (view.state, view.route, view.target) == ("recording", "lap", None)
    assert [(p.x, p.y) for p in view.points] == [(1.0, 2.0), (1.5, 2.0)]  # a read is not part of the route
    rrn.on_control(b"stop")
    assert rrn.route_view().points == []
