"""Which commands on tello/<id>/cmd count as the pilot taking over (DroneRrn, no Zenoh)."""

from __future__ import annotations

from pathlib import Path

import pytest

from common import codec
from common.codec import Rejection
from common.models import Command, FlightState
from services.rrn.config import RrnConfig
from services.rrn.drone import DroneRrn
from tests.rrn.helpers import write_route
from tests.support import messages


@pytest.fixture
def repeating(tmp_path: Path) -> DroneRrn:
    now = [1000.0]
    rrn = DroneRrn("1", RrnConfig(routes_dir=tmp_path), clock=lambda: now[0])
    write_route(rrn.store.path_of("l"))
    rrn.on_pose_payload(codec.to_msgpack(messages.pose("1", now[0], z=0.0, state=FlightState.STANDBY)))
    out = rrn.on_control(b"repeat l open")
    assert [c.sdk_text() for c in out.commands] == ["takeoff"] and rrn.repeating
    return rrn


@pytest.mark.parametrize("text", ["land", "rc 0 0 0 0", "forward 20", "emergency", "stop"])
def test_a_pilot_flight_command_aborts_the_repeat_and_nothing_is_sent(repeating: DroneRrn, text: str):
    out = repeating.on_cmd(Command.from_text(text, source="teleop"))
    assert out.commands == [] and not repeating.repeating
    status = repeating.status()
    assert status.state == "aborted" and f"pilot command {text!r}" in (status.reason or "")
    assert [e.action for e in out.events] == ["aborted"]


@pytest.mark.parametrize(
    "decoded",
    [
        Command.from_text("battery?"),
        Command.from_text("speed 50"),
        Command.from_text("forward 50", source="rrn"),
        Rejection("malformed JSON"),
    ],
)
def test_reads_settings_rrn_itself_and_garbage_leave_the_repeat_alone(repeating: DroneRrn, decoded):
    repeating.on_cmd(decoded)
    assert repeating.repeating and repeating.status().state == "repeating"
