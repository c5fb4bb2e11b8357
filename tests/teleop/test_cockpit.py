"""The cockpit driven headless by Textual's Pilot, against a real router."""

from __future__ import annotations

import re
import time

import pytest
import zenoh

from common import codec, keys
from common.models import Command, DriverStatus, Event, FlightState, RrnStatus
from common.session import put_msg
from tests.support import Collector, free_tcp_port
from tests.teleop.harness import make_cockpit, pose, run_cockpit, state_frame, text_of, until


@pytest.mark.timeout(40)
def test_t_w_space_l_put_takeoff_rc_stop_land_on_cmd_in_order_and_in_the_log(
    router: str, zsession: zenoh.Session, tmp_path
):
    got = Collector(zsession, keys.cmd("1"), Command)
    # a long hold: a loaded machine may leave gaps between the key presses; order is what counts here
    cockpit = make_cockpit(router, ["1"], tmp_path, hold_first_s=2.0, hold_repeat_s=2.0)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("t")
        for _ in range(8):  # a held W: the terminal's auto-repeat
            await pilot.press("w")
            await pilot.pause(0.04)
        await pilot.press("space")
        await pilot.press("l")
        await until(pilot, lambda: any(c.cmd == "land" for c in got.snapshot()), 5.0, "land on tello/1/cmd")

    run_cockpit(cockpit, body)
    texts = [c.sdk_text() for c in got.snapshot()]
    assert texts[0] == "takeoff"
    first_stop = texts.index("stop")
    assert set(texts[1 : first_stop - 1]) == {"rc 0 50 0 0"} and len(texts[1 : first_stop - 1]) >= 2
    assert texts[first_stop - 1] == "rc 0 0 0 0"
    assert texts[first_stop:] == ["stop", "land"]
    assert all(c.source == "teleop" and c.token for c in got.snapshot())
    assert len({c.token for c in got.snapshot()}) == len(texts)
    rows = cockpit.log_rows()
    assert [r["command"] for r in rows] == texts
    assert [r["token"] for r in rows] == [str(c.token) for c in got.snapshot()]
    stamps = [float(r["t"]) for r in rows]
    assert stamps == sorted(stamps) and abs(stamps[0] - time.time()) < 60
    assert all(r["utc"].endswith("+00:00") and r["id"] == "1" and r["kind"] == "cmd" for r in rows)


@pytest.mark.timeout(30)
def test_battery_at_9_percent_shows_the_red_warning(router: str, zsession: zenoh.Session, tmp_path):
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        put_msg(zsession, keys.state("1"), state_frame("1", bat=15))
        await until(pilot, lambda: app.query_one("#battery").has_class("warn"), 5.0, "yellow battery")
        assert not app.query_one("#battery-warning").display
        put_msg(zsession, keys.state("1"), state_frame("1", bat=9))
        await until(pilot, lambda: app.query_one("#battery").has_class("critical"), 5.0, "red battery")
        warning = app.query_one("#battery-warning")
        assert warning.display
        assert "BATTERY 9%" in text_of(app, "#battery-warning")
        assert "9 %" in text_of(app, "#battery")

    run_cockpit(cockpit, body)


@pytest.mark.timeout(30)
def test_cockpit_shows_pose_flight_state_link_and_command_outcome(
    router: str, zsession: zenoh.Session, tmp_path
):
    cockpit = make_cockpit(router, ["1"], tmp_path)

    def answer_commands(sample: zenoh.Sample) -> None:
        c = codec.decode(sample.payload.to_bytes(), Command)
        if c.cmd == "takeoff":
            put_msg(
                zsession,
                keys.events("1"),
                Event(
                    type="answered",
                    id="1",
                    t=time.time(),
                    cmd="takeoff",
                    reply="ok",
                    token=c.token,
                    rtt_ms=42.0,
                ),
            )

    sub = zsession.declare_subscriber(keys.cmd("1"), answer_commands)
    status = DriverStatus(
        id="1",
        t=time.time(),
        link="up",
        state_age=0.1,
        queue=0,
        battery=80,
        flying=True,
        last_cmd="takeoff",
        last_reply="ok",
        controllers=("teleop",),
    )
    queryable = zsession.declare_queryable(
        keys.driver_status("1"), lambda q: q.reply(keys.driver_status("1"), status.model_dump_json().encode())
    )

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        assert "no twin" in text_of(app, "#flight")
        for x in (0.0, 0.3, 0.6, 0.9):
            put_msg(zsession, keys.twin_pose("1"), pose("1", x=x, state=FlightState.MOVING_FORWARDS))
        put_msg(zsession, keys.state("1"), state_frame("1", templ=72, temph=90))
        await pilot.press("t")
        await until(pilot, lambda: "answered ok" in text_of(app, "#commands"), 5.0, "takeoff answered")
        await until(pilot, lambda: "link up" in text_of(app, "#link"), 5.0, "driver link up")
        flight = text_of(app, "#flight")
        assert "MovingForwards" in flight and "+0.90 m" in flight
        assert "tof 90 cm" in flight and "h 80 cm" in flight
        track = text_of(app, "#track")
        assert "o" in track and "↑" in track
        svg = app.export_screenshot()
        for expected in ("MovingForwards", "takeoff", "answered", "router", "battery", "90"):
            assert expected in svg, expected

    try:
        run_cockpit(cockpit, body)
    finally:
        sub.undeclare()
        queryable.undeclare()


@pytest.mark.timeout(30)
def test_screenshot_of_the_cockpit_in_a_known_state(tmp_path):
    cockpit = make_cockpit(f"tcp/127.0.0.1:{free_tcp_port()}", ["1", "2"], tmp_path)
    fleet = cockpit.fleet
    fleet.set_router("up")
    for i in range(11):
        fleet.on_pose(pose("1", x=i / 10, y=i / 20, state=FlightState.MOVING_FORWARDS, battery=9))
    fleet.on_state(state_frame("1", bat=9, templ=72, temph=90))
    fleet.on_status(
        DriverStatus(
            id="1",
            t=time.time(),
            link="up",
            state_age=0.1,
            queue=0,
            battery=9,
            flying=True,
            last_cmd="takeoff",
            last_reply="ok",
            controllers=("teleop",),
        )
    )
    fleet.on_sent("1", "tok-1", "takeoff")
    fleet.on_event(Event(type="answered", id="1", t=time.time(), reply="ok", token="tok-1", rtt_ms=812.0))
    fleet.on_event(
        Event(
            type="rejected",
            id="1",
            t=time.time(),
            cmd="forward 900",
            reason="forward: x=900 out of range 20..500",
        )
    )
    fleet.on_rrn(RrnStatus(id="1", t=time.time(), state="recording", route="r1", step=3, steps=10))

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.pause(0.3)
        path = cockpit.app.save_screenshot("cockpit.svg", str(tmp_path))
        # the SVG splits each line into one <text> per style: join them back into plain text
        svg = re.sub(r"<[^>]+>", "", open(path).read()).replace("&#160;", " ")
        for expected in (
            "MovingForwards",
            "+1.00 m",
            "+0.50 m",
            "BATTERY 9%",
            "LAND NOW",
            "takeoff",
            "answered ok (812 ms)",
            "out of range 20..500",
            "recording",
            "step 4/10",
            "router up",
            "driver link up",
            "ctl teleop",
            "1 9%",
            "tof 90 cm",
            "72",
            "90",
        ):
            assert expected in svg, expected
        assert "no twin" not in svg and "no driver" not in svg

    run_cockpit(cockpit, body, connect=False)
