"""tello-cli status against a real router: the readable view of a drone's pad fields, map distances, guard."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

from common import keys
from common.models import Event
from common.session import put_msg
from tests.deploy.test_client import cli
from tests.teleop.harness import pose, state_frame

POSE = pose("1", x=1.0).model_copy(
    update={"fence_distance": 1.5, "obstacle_distance": 0.42, "obstacle": "pillar"}
)
FRAME = state_frame("1").model_copy(
    update={"mid": 2, "pad_x": 10, "pad_y": -3, "pad_z": 79, "mpry": (0, 1, -20)}
)
REFUSED = Event(
    type="rejected",
    id="1",
    t=1.0,
    cmd="forward 300",
    reason="guard: forward 300 crosses obstacle pillar on leg 1",
)


@contextmanager
def drone_one(session: zenoh.Session) -> Iterator[None]:
    """A driver's and a twin's output for drone 1, as they would put it: state, pose and a guard refusal."""
    stop = threading.Event()

    def publish() -> None:
        while not stop.is_set():
            put_msg(session, keys.state("1"), FRAME)
            put_msg(session, keys.twin_pose("1"), POSE)
            put_msg(session, keys.events("1"), REFUSED)
            stop.wait(0.1)

    worker = threading.Thread(target=publish, daemon=True)
    worker.start()
    try:
        yield
    finally:
        stop.set()
        worker.join(5)


def test_status_prints_one_readable_line_with_the_map_distances_and_the_pad(router, zsession, capsys):
    with drone_one(zsession):
        assert cli(router, "status", "1", "--timeout", "10") == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "drone 1   |   Hovering   x +1.00  y +0.00  z +0.80 m   yaw +0°   |   fence 1.50 m   obstacle pillar 0.42 m"
        "   |   bat 80 %   |   over pad m2   x +10   y -3   z +79 cm   mpry +0° +1° -20°"
    ]


def test_status_of_a_silent_drone_says_what_is_missing(router, capsys):
    assert cli(router, "status", "7", "--timeout", "0.5") == 0
    assert capsys.readouterr().out.splitlines() == ["drone 7   |   no twin pose   |   no state frame"]


def test_status_follow_adds_the_guards_decisions_as_they_come(router, zsession, capsys):
    with drone_one(zsession):
        assert (
            cli(router, "status", "1", "--follow", "--every", "0.5", "--duration", "2", "--timeout", "10")
            == 0
        )
    lines = capsys.readouterr().out.splitlines()
    assert "drone 1   |   guard refused forward 300 crosses obstacle pillar on leg 1" in lines
    assert sum("over pad m2" in line for line in lines) >= 2  # the first status and at least one repeat


def test_status_refuses_a_bad_interval_before_connecting(capsys):
    assert cli("tcp/127.0.0.1:1", "status", "1", "--every", "0") == 2
    assert "--every" in capsys.readouterr().err
