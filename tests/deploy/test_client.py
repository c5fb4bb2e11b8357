"""tello-cli against a real router: what a person types reaches the right key, decoded output is JSON."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import pytest
import zenoh

from common import codec, keys
from common.client import decode_payload, parse_rrn, run
from common.liveliness import is_alive
from common.models import Command, FlightState, SimFaults
from common.session import put_msg
from tests.support import Inbox, Processes, client_config, messages, wait_until


@pytest.fixture
def elsewhere(router: str) -> Iterator[zenoh.Session]:
    """A second session of the test's own: what it sees has gone through the router."""
    with zenoh.open(client_config(router)) as session:
        yield session


def cli(router: str, *argv: str) -> int:
    try:
        return run(["--zenoh", router, *argv])
    except SystemExit as exc:
        return int(exc.code or 0)


def test_send_puts_a_msgpack_command_with_source_cli(
    router: str, zsession: zenoh.Session, elsewhere: zenoh.Session
):
    inbox = Inbox(zsession, keys.cmd("1"))
    inbox.reached_router(elsewhere)
    assert cli(router, "send", "1", "forward", "50", "--no-wait") == 0
    key, payload, encoding = inbox.wait()[0]
    assert key == "tello/1/cmd"
    assert encoding.startswith(codec.MSGPACK)
    command = codec.decode(payload, Command)
    assert (command.sdk_text(), command.source) == ("forward 50", "cli")


def test_send_out_of_range_fails_in_one_line_and_sends_nothing(
    router: str, zsession: zenoh.Session, elsewhere: zenoh.Session, capsys
):
    inbox = Inbox(zsession, keys.cmd("1"))
    inbox.reached_router(elsewhere)
    assert cli(router, "send", "1", "forward", "5000") == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "5000" in err and "\n" not in err
    assert inbox.marked(elsewhere) == []


def test_get_prints_one_json_line_per_reply(
    router: str, zsession: zenoh.Session, elsewhere: zenoh.Session, capsys
):
    def answer(drone: str):
        def on_query(query: zenoh.Query) -> None:
            payload, enc = codec.encode(messages.pose(drone, 1.0, x=0.5))
            query.reply(keys.twin_pose(drone), payload, encoding=zenoh.Encoding(enc))

        return on_query

    queryables = [zsession.declare_queryable(keys.twin_pose(d), answer(d)) for d in ("1", "2")]
    wait_until(
        lambda: len(list(elsewhere.get("tello/*/twin/pose", timeout=1.0))) == 2,
        10.0,
        what="both queryables at the router",
    )
    assert cli(router, "get", "tello/*/twin/pose") == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert sorted(line["key"] for line in lines) == ["tello/1/twin/pose", "tello/2/twin/pose"]
    assert all(line["value"]["flight_state"] == "Hovering" for line in lines)
    for q in queryables:
        q.undeclare()


def test_get_without_replies_says_so_and_fails(router: str, capsys):
    assert cli(router, "get", "tello/nobody/twin/pose", "--timeout", "0.5") == 1
    assert "no replies" in capsys.readouterr().err


def test_fault_is_validated_and_sent_as_a_json_map(
    router: str, zsession: zenoh.Session, elsewhere: zenoh.Session, capsys
):
    inbox = Inbox(zsession, keys.sim_faults("3"))
    inbox.reached_router(elsewhere)
    assert cli(router, "fault", "3", '{"bogus": 1}') == 2
    assert "bogus" in capsys.readouterr().err
    assert cli(router, "fault", "3", '{"drop_replies": true}') == 1  # no sim serves drone 3 yet
    assert "no sim serves drone 3" in capsys.readouterr().err and not inbox.samples
    sim = elsewhere.liveliness().declare_token(keys.alive("3", "sim"))
    assert cli(router, "fault", "3", '{"drop_replies": true}') == 0
    sim.undeclare()
    _, payload, _ = inbox.wait()[0]
    assert SimFaults.model_validate_json(payload).drop_replies == 1.0
    assert len(inbox.samples) == 1


def test_rrn_and_record_put_their_text_on_the_control_keys(
    router: str, zsession: zenoh.Session, elsewhere: zenoh.Session
):
    rrn = Inbox(zsession, keys.rrn_control("1"))
    record = Inbox(zsession, keys.twin_record("1"))
    rrn.reached_router(elsewhere)
    record.reached_router(elsewhere)
    assert cli(router, "rrn", "1", "stop") == 1 and cli(router, "record", "1", "start") == 1  # none serves 1
    tokens = [elsewhere.liveliness().declare_token(keys.alive("1", s)) for s in ("rrn", "twin")]
    try:
        assert cli(router, "rrn", "1", "repeat", "last", "closed") == 0
        assert cli(router, "record", "1", "start") == 0
    finally:
        for token in tokens:
            token.undeclare()
    assert rrn.wait()[0][1] == b"repeat last closed"
    assert record.wait()[0][1] == b"start"


@pytest.mark.parametrize(
    "action,rest,expected",
    [
        ("record", [], "record"),
        ("record", ["square"], "record square"),
        ("abort", [], "abort"),
        ("repeat", ["last"], "repeat last"),
        ("repeat", ["r1", "open"], "repeat r1 open"),
        ("repeat", ["last", "on", "2", "3"], "repeat last on 2 3"),
        ("repeat", ["r1", "closed", "on", "1", "2"], "repeat r1 closed on 1 2"),
    ],
)
def test_rrn_control_text(action: str, rest: list[str], expected: str):
    assert parse_rrn(action, rest) == expected


@pytest.mark.parametrize(
    "action,rest",
    [
        ("repeat", []),
        ("repeat", ["last", "sideways"]),
        ("stop", ["x"]),
        ("repeat", ["last", "on"]),
        ("repeat", ["last", "on", "a/b"]),
        ("repeat", ["last", "on", "*"]),
        ("record", ["a", "b"]),
    ],
)
def test_rrn_control_refuses_bad_arguments(action: str, rest: list[str]):
    with pytest.raises(ValueError):
        parse_rrn(action, rest)


def test_decode_payload_handles_msgpack_json_text_and_binary():
    assert decode_payload(codec.to_msgpack(Command.from_text("up 20")), codec.MSGPACK)["cmd"] == "up"
    assert decode_payload(b'{"a": 1}', codec.JSON) == {"a": 1}
    assert decode_payload(b"takeoff", "zenoh/bytes") == "takeoff"
    assert decode_payload(b"\xff\xfe\x00", "zenoh/bytes") == {"base64": "//4A"}


@pytest.mark.timeout(60)
def test_watch_prints_msgpack_and_json_samples_with_their_keys_and_ends_after_count(
    router: str, zsession: zenoh.Session, procs: Processes
):
    watcher = procs.start(
        "watch", "-m", "common.client", "--zenoh", router, "watch", "tello/*/twin/pose", "--count", "2"
    )
    pose = messages.pose("1", 1.0, x=0.1, y=0.2, z=0.3, yaw=4.0, state=FlightState.STANDBY)
    # The watcher subscribes some time after it starts: publish until it has seen two samples.
    deadline = time.monotonic() + 30
    while watcher.alive() and time.monotonic() < deadline:
        put_msg(zsession, keys.twin_pose("1"), pose)
        zsession.put(
            keys.twin_pose("2"),
            codec.to_json(pose.model_copy(update={"id": "2"})),
            encoding=zenoh.Encoding(codec.JSON),
        )
        time.sleep(0.1)
    assert watcher.popen.wait(10) == 0
    lines = [json.loads(line) for line in watcher.log().splitlines() if line.startswith("{")]
    assert len(lines) == 2
    assert {line["key"] for line in lines} <= {"tello/1/twin/pose", "tello/2/twin/pose"}
    assert all(line["value"]["x"] == 0.1 for line in lines)


def test_alive_lists_the_liveliness_tokens(
    router: str, zsession: zenoh.Session, elsewhere: zenoh.Session, capsys
):
    token = zsession.liveliness().declare_token(keys.alive("4", "twin"))
    wait_until(
        lambda: is_alive(elsewhere, keys.alive("4", "twin"), timeout=1.0),
        10.0,
        what="the token at the router",
    )
    assert cli(router, "alive") == 0
    assert [json.loads(line)["key"] for line in capsys.readouterr().out.splitlines()] == [
        "tello/4/alive/twin"
    ]
    token.undeclare()


@pytest.mark.parametrize(
    "argv,message",
    [
        (["watch", "a//b"], "watch: not a key expression"),
        (["send", "1", "battery?", "--timeout", "0"], "--timeout must be positive"),
        (["video", "1", "--out", "/nonexistent-dir/v.mp4"], "no such directory"),
    ],
)
def test_cli_mistakes_end_in_one_line_before_connecting(argv: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        run(["--zenoh", "tcp/127.0.0.1:9", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
