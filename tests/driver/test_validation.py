"""Every invalid command is rejected with a reason, nothing reaches the drone, the next valid one flies."""

from __future__ import annotations

import json

import msgpack
import pytest

from services.driver.safety import Limits, Send
from tests.driver.harness import Harness

INVALID: list[tuple[str, bytes]] = [
    ("distance too short", b"forward 19"),
    ("distance too long", b"forward 501"),
    ("negative distance", b"up -50"),
    ("angle zero", b"cw 0"),
    ("angle too large", b"ccw 361"),
    ("speed too low", b"speed 9"),
    ("speed too high", b"speed 101"),
    ("rc channel too high", b"rc 0 101 0 0"),
    ("rc channel too low", b"rc -101 0 0 0"),
    ("rc too few channels", b"rc 0 0 0"),
    ("rc too many channels", b"rc 0 0 0 0 0"),
    ("float distance", b"forward 50.5"),
    ("word as distance", b"forward fifty"),
    ("missing argument", b"forward"),
    ("extra argument", b"takeoff now"),
    ("bad flip direction", b"flip x"),
    ("go all within 20", b"go 10 10 10 50"),
    ("go speed too high", b"go 100 0 0 101"),
    ("curve speed too high", b"curve 100 0 0 200 100 0 61"),
    ("curve collinear", b"curve 50 0 0 100 0 0 30"),
    ("unknown word", b"barrel-roll"),
    ("unknown word with args", b"hover 5"),
    ("empty payload", b""),
    ("whitespace only", b"   "),
    ("garbage bytes", bytes(range(128, 256))),
    ("nul bytes", b"\x00\x01\x02takeoff"),
    ("1 MB payload", b"forward 50 " * 100_000),
    ("malformed JSON", b'{"cmd": "forward", "args": [50'),
    ("JSON array", b'["forward", 50]'),
    ("JSON unknown field", json.dumps({"cmd": "forward", "args": [50], "speed": 3}).encode()),
    ("JSON string distance", json.dumps({"cmd": "forward", "args": ["50"]}).encode()),
    ("JSON bool distance", json.dumps({"cmd": "forward", "args": [True]}).encode()),
    ("JSON bool angle", json.dumps({"cmd": "cw", "args": [True]}).encode()),
    ("JSON bool pad direction", json.dumps({"cmd": "mdirection", "args": [True]}).encode()),
    ("JSON float angle", json.dumps({"cmd": "cw", "args": [90.5]}).encode()),
    ("JSON bool token", json.dumps({"cmd": "takeoff", "token": True}).encode()),
    ("msgpack bool angle", msgpack.packb({"cmd": "ccw", "args": [True]})),
    ("JSON null cmd", json.dumps({"cmd": None}).encode()),
    ("JSON out of range", json.dumps({"cmd": "cw", "args": [720]}).encode()),
    ("JSON missing cmd", json.dumps({"args": [50]}).encode()),
    ("JSON long token", json.dumps({"cmd": "takeoff", "token": "x" * 100}).encode()),
    ("msgpack unknown field", msgpack.packb({"cmd": "land", "force": 1})),
    ("msgpack out of range", msgpack.packb({"cmd": "rc", "args": [0, 0, 200, 0]})),
    ("msgpack list", msgpack.packb(["takeoff"])),
    ("msgpack integer", msgpack.packb(42)),
    ("msgpack nested args", msgpack.packb({"cmd": "forward", "args": [[50]]})),
    ("wifi is not forwarded", b"wifi myssid mypassword"),
    ("ap is not forwarded", b"ap myssid mypassword"),
    ("ap without password", b"ap myssid"),
    ("go pad id out of range", b"go 100 0 0 50 m9"),
    ("go pad as a word", b"go 100 0 0 50 pad1"),
    ("go pad with speed too high", b"go 100 0 0 101 m1"),
    ("go pad all within 20", b"go 10 10 10 50 m1"),
    ("curve pad point within 20", b"curve 10 10 10 100 100 0 30 m2"),
    ("curve pad two pads", b"curve 100 0 0 100 100 0 30 m1 m2"),
    ("jump without second pad", b"jump 100 0 80 50 90 m1"),
    ("jump yaw too large", b"jump 100 0 80 50 361 m1 m2"),
    ("jump bad pad", b"jump 100 0 80 50 90 m1 m0"),
    ("jump all within 20", b"jump 10 0 20 50 90 m1 m2"),
    ("mon with an argument", b"mon 1"),
    ("mdirection too high", b"mdirection 3"),
    ("mdirection missing", b"mdirection"),
    ("setfps unknown rate", b"setfps ultra"),
    ("setbitrate too high", b"setbitrate 6"),
    ("setresolution unknown", b"setresolution 4k"),
    ("downvision 2", b"downvision 2"),
    ("motoron with an argument", b"motoron 5"),
]


def test_the_table_is_large_enough() -> None:
    assert len(INVALID) >= 30


@pytest.mark.parametrize("why,payload", INVALID, ids=[w for w, _ in INVALID])
def test_invalid_command_is_rejected_with_a_reason(why: str, payload: bytes) -> None:
    h = Harness.flying()
    h.advance(0.3)
    sent_before = len(h.sent)
    actions = h.payload(payload)
    h.advance(0.3)
    assert [a.type for a in actions if not isinstance(a, Send)] == ["rejected"], why
    assert actions[0].reason, why
    assert not any(isinstance(a, Send) for a in actions)
    assert len(h.sent) == sent_before, f"{why}: something was sent: {h.sent[sent_before:]}"
    assert h.safety.rejected == 1
    h.payload(b"forward 50")
    h.advance(0.2)
    assert h.last_sent() == "forward 50"


@pytest.mark.parametrize("text", ["wifi myssid mypassword", "ap myssid mypassword"])
def test_network_commands_pass_when_the_driver_allows_them(text: str) -> None:
    h = Harness(limits=Limits(allow_network_change=True))
    h.connect()
    assert h.cmd(text)[0].type == "accepted"
    h.advance(0.2)
    assert h.last_sent() == text
    h.reply("OK,drone will reboot in 3s" if text.startswith("ap") else "ok")
    assert h.of("answered")[-1].cmd == text


@pytest.mark.parametrize(
    "text",
    [
        "go 0 0 100 50 m1",
        "go 50 0 100 50 m-2",
        "curve 100 0 80 100 100 80 30 m-1",
        "jump 100 0 80 50 90 m1 m2",
        "mon",
        "moff",
        "mdirection 2",
        "motoron",
        "motoroff",
        "setfps middle",
        "setbitrate 0",
        "setresolution high",
        "downvision 1",
    ],
)
def test_new_sdk_commands_are_passed_to_the_drone(text: str) -> None:
    h = Harness.flying()
    h.advance(0.3)
    assert h.cmd(text)[0].type == "accepted"
    h.advance(0.2)
    assert h.last_sent() == text


@pytest.mark.parametrize("text", ["reboot", "ap myssid mypassword"])
def test_a_restart_of_the_drone_is_refused_while_it_flies(text: str) -> None:
    h = Harness(limits=Limits(allow_network_change=True))
    h.fly()
    h.advance(0.3)
    sent_before = len(h.sent)
    note = h.cmd(text)[0]
    assert note.type == "rejected" and "not while it flies" in (note.reason or "")
    h.advance(0.3)
    assert len(h.sent) == sent_before


def test_a_pad_not_seen_fails_the_command_and_the_drone_keeps_hovering() -> None:
    h = Harness.flying()
    h.advance(0.3)
    h.cmd("go 0 0 100 50 m3", token="pad", wait=0.2)
    h.reply("Error. Not valid marker")
    assert h.of("failed")[-1].token == "pad"
    assert h.safety.fs.flying and not h.of("failsafe")
    h.cmd("go 100 0 0 50")  # an error to a move in the drone's own frame still lands
    h.advance(0.2)
    h.reply("error")
    assert h.of("failsafe")[-1].action == "land"


def test_rejection_keeps_the_clients_token() -> None:
    h = Harness()
    h.connect()
    h.payload(json.dumps({"cmd": "forward", "args": [5], "token": "abc", "source": "rrn"}).encode())
    note = h.of("rejected")[-1]
    assert (note.token, note.source) == ("abc", "rrn")
    assert "out of range" in (note.reason or "")


@pytest.mark.parametrize(
    "payload",
    [
        b"takeoff",
        b"  forward 50\r\n",
        json.dumps({"cmd": "forward", "args": [50]}).encode(),
        msgpack.packb({"cmd": "forward", "args": [50], "source": "teleop", "token": 3}),
    ],
)
def test_all_three_forms_are_accepted(payload: bytes) -> None:
    h = Harness()
    h.connect()
    assert h.payload(payload)[0].type == "accepted"
