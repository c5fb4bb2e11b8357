"""The cockpit driven headless by Textual's Pilot, against a real router."""

from __future__ import annotations

import html
import re
import time

import pytest
import zenoh
from rich.text import Text
from textual.content import Content

from common import codec, keys
from common.models import Command, DriverStatus, Event, FlightState, Pose, RrnStatus, StateFrame, VideoHealth
from common.session import put_msg
from services.teleop import view
from services.teleop.config import TeleopConfig
from services.teleop.model import Fleet
from tests.support import Collector, free_tcp_port, messages
from tests.teleop.harness import make_cockpit, pose, run_cockpit, state_frame, text_of, until

# Every field a distinct value, so that no line can pass by showing another field's value.
KNOWN_FRAME = dict(
    id="1",
    seq=7,
    recv_time=0.0,
    pitch=3,
    roll=-4,
    yaw=-12,
    vgx=5,
    vgy=-6,
    vgz=7,
    templ=61,
    temph=63,
    tof=95,
    h=83,
    bat=87,
    baro=182.36,
    time=14,
    agx=-2.0,
    agy=1.5,
    agz=-999.0,
)
KNOWN_READINGS = [
    "bat 87 %   time 14 s (motors on)",
    "pitch +3°   roll -4°   yaw -12° (cw+)",
    "vgx +5   vgy -6   vgz +7 dm/s",
    "agx -2   agy +1.5   agz -999 (0.001 g)",
    "tof 95 cm   h 83 cm   baro 182.36 m",
    "templ 61 °C   temph 63 °C",
]
# A loaded machine may take seconds to start the app: these tests check the rendering, not the
# ageing, which test_state_frames_that_stopped_are_named_and_the_last_readings_kept checks on a fake clock.
NEVER_OLD = dict(state_timeout_s=60.0, twin_timeout_s=60.0)


def known_frame(**changes: object) -> StateFrame:
    return StateFrame.model_validate({**KNOWN_FRAME, **changes})


def known_pose() -> Pose:
    return messages.pose("1", x=1.25, y=-0.5, z=0.83, yaw=12.0, vx=0.3, vy=-0.1, vz=0.05, uncertainty=0.12)


def colour_after(content: Content, label: str) -> str:
    """The style of the text right after `label` in a rendered panel."""
    at = content.plain.index(label) + len(label)
    return " ".join(str(span.style) for span in content.spans if span.start <= at < span.end)


def panel(app, name: str) -> Content:  # type: ignore[no-untyped-def]
    visual = app.query_one(f"#{name}").visual
    assert isinstance(visual, Content)
    return visual


def screen_text(app) -> str:  # type: ignore[no-untyped-def]
    """The screen as plain text: the SVG screenshot splits each line into one <text> per style."""
    return html.unescape(re.sub(r"<[^>]+>", "", app.export_screenshot())).replace("\xa0", " ")


def plain(markup: str) -> str:
    return Text.from_markup(markup).plain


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
    status = messages.driver_status("1")
    queryable = zsession.declare_queryable(
        keys.driver_status("1"), lambda q: q.reply(keys.driver_status("1"), status.model_dump_json().encode())
    )

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        assert "no twin" in text_of(app, "#twin")
        for x in (0.0, 0.3, 0.6, 0.9):
            put_msg(zsession, keys.twin_pose("1"), pose("1", x=x, state=FlightState.MOVING_FORWARDS))
        put_msg(zsession, keys.state("1"), state_frame("1", templ=72, temph=90))
        await pilot.press("t")
        await until(pilot, lambda: "answered ok" in text_of(app, "#commands"), 5.0, "takeoff answered")
        await until(pilot, lambda: "link up" in text_of(app, "#link"), 5.0, "driver link up")
        await until(pilot, lambda: "x +0.90 m" in text_of(app, "#twin"), 5.0, "the last pose")
        assert "MovingForwards" in text_of(app, "#twin")
        assert "tof 90 cm" in text_of(app, "#drone") and "h 80 cm" in text_of(app, "#drone")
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
    fleet.on_status(messages.driver_status("1", battery=9))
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


@pytest.mark.timeout(30)
def test_the_drone_panel_shows_every_field_of_a_known_state_frame_and_the_twin_panel_its_estimate(tmp_path):
    cockpit = make_cockpit(f"tcp/127.0.0.1:{free_tcp_port()}", ["1"], tmp_path, **NEVER_OLD)
    cockpit.fleet.on_state(known_frame())
    cockpit.fleet.on_pose(known_pose())

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await pilot.pause(0.3)
        drone = text_of(app, "#drone").splitlines()
        assert drone[0].startswith("live frame 7, ") and drone[0].endswith(" s ago")
        assert drone[1:] == KNOWN_READINGS
        twin = text_of(app, "#twin").splitlines()
        assert twin[0].startswith("Hovering   fresh ")
        assert twin[1:] == [
            "x +1.25 m   y -0.50 m   z +0.83 m",
            "yaw +12.0° (ccw+)   ±0.12 m",
            "vx +0.30   vy -0.10   vz +0.05 m/s",
        ]
        assert app.query_one("#drone").border_title == "drone 1: its own readings (tello/1/state)"
        assert app.query_one("#twin").border_title == "twin's estimate (REP-103 world)"
        screen = screen_text(app)
        assert "drone 1: its own readings (tello/1/state)" in screen
        assert "twin's estimate (REP-103 world)" in screen

    run_cockpit(cockpit, body, connect=False)


@pytest.mark.timeout(30)
def test_the_motor_temperatures_are_green_when_low_and_red_when_high(tmp_path):
    cockpit = make_cockpit(
        f"tcp/127.0.0.1:{free_tcp_port()}", ["1"], tmp_path, temp_warm=70, temp_hot=85, **NEVER_OLD
    )

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        cockpit.fleet.on_state(known_frame(templ=40, temph=90))
        await until(pilot, lambda: "temph 90 °C" in text_of(app, "#drone"), 5.0, "the hot frame")
        assert colour_after(panel(app, "drone"), "templ ") == "green"
        assert colour_after(panel(app, "drone"), "temph ") == "red"
        cockpit.fleet.on_state(known_frame(templ=72, temph=84))
        await until(pilot, lambda: "temph 84 °C" in text_of(app, "#drone"), 5.0, "the warm frame")
        assert colour_after(panel(app, "drone"), "templ ") == "yellow"
        assert colour_after(panel(app, "drone"), "temph ") == "yellow"

    run_cockpit(cockpit, body, connect=False)


@pytest.mark.timeout(30)
def test_without_a_twin_the_drone_readings_still_show(tmp_path):
    cockpit = make_cockpit(f"tcp/127.0.0.1:{free_tcp_port()}", ["1"], tmp_path, **NEVER_OLD)
    cockpit.fleet.on_state(known_frame())

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await pilot.pause(0.3)
        assert text_of(app, "#drone").splitlines()[1:] == KNOWN_READINGS
        assert text_of(app, "#twin") == "no twin: nothing on tello/1/twin/pose"

    run_cockpit(cockpit, body, connect=False)


@pytest.mark.timeout(30)
def test_without_state_frames_the_drone_panel_says_so_and_the_twin_still_shows(tmp_path):
    cockpit = make_cockpit(f"tcp/127.0.0.1:{free_tcp_port()}", ["1"], tmp_path, **NEVER_OLD)
    cockpit.fleet.on_pose(known_pose())

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await pilot.pause(0.3)
        assert text_of(app, "#drone") == "no state frames from the drone: nothing on tello/1/state yet"
        assert "x +1.25 m   y -0.50 m   z +0.83 m" in text_of(app, "#twin")

    run_cockpit(cockpit, body, connect=False)


def test_state_frames_that_stopped_are_named_and_the_last_readings_kept():
    now = [100.0]
    fleet = Fleet(["1"], clock=lambda: now[0])
    fleet.on_state(known_frame())
    fleet.on_pose(known_pose())
    now[0] += 3.0
    cfg = TeleopConfig(state_timeout_s=1.0, twin_timeout_s=2.0)
    drone = plain(view.drone(fleet.snapshot("1"), cfg)).splitlines()
    assert drone[0] == "no state frames for 3 s: the last one reads"
    assert drone[1:] == KNOWN_READINGS
    twin = plain(view.twin(fleet.snapshot("1"), cfg)).splitlines()
    assert twin[0] == "no twin for 3 s: its last pose reads"
    assert twin[1] == "x +1.25 m   y -0.50 m   z +0.83 m"


def test_the_readings_carry_their_configured_units_and_flag_odd_values():
    fleet = Fleet(["1"], clock=lambda: 0.0)
    fleet.on_state(known_frame(tof=6553, mid=-1, out_of_range=("vgx", "agz")))
    drone = plain(view.drone(fleet.snapshot("1"), TeleopConfig(velocity_unit="cm/s"))).splitlines()
    assert drone[0] == "live frame 7, 0.0 s ago"
    assert drone[1] == "bat 87 %   time 14 s (motors on)"
    assert drone[3] == "vgx +5   vgy -6   vgz +7 cm/s"
    assert drone[5] == "tof 6553 cm (out of range)   h 83 cm   baro 182.36 m"
    assert drone[7] == "mid -1: no pad in view"
    assert drone[8] == "clamped to the SDK's bounds: vgx, agz"


def test_the_link_panel_shows_the_current_drones_camera_health_from_the_driver_status():
    fleet = Fleet(["1", "2"], clock=lambda: 50.0)
    cfg = TeleopConfig()

    def status(drone: str, video: VideoHealth | None) -> DriverStatus:
        return messages.driver_status(drone, 50.0, flying=False, video=video)

    def health(fps: float, gaps: int, age: float | None) -> VideoHealth:
        return VideoHealth(fps=fps, kbps=420.0, frames=300, key_frames=10, gaps=gaps, dropped=0, age=age)

    fleet.on_status(status("1", health(29.6, 2, 0.03)))
    fleet.on_status(status("2", None))
    one = plain(view.link(fleet.snapshot("1"), cfg)).splitlines()
    assert "camera  30 fps   420 kbps   gaps 2" in one
    assert "camera  off" in plain(view.link(fleet.snapshot("2"), cfg)).splitlines()  # never streamed
    fleet.on_status(status("1", health(0.0, 2, 4.2)))
    assert "camera  stopped 4 s   gaps 2" in plain(view.link(fleet.snapshot("1"), cfg)).splitlines()


def test_an_edu_frame_shows_which_pad_it_sees_and_where_the_drone_is_over_it():
    fleet = Fleet(["1"], clock=lambda: 0.0)
    fleet.on_state(known_frame(mid=3, pad_x=12, pad_y=-4, pad_z=81, mpry=(1, -2, -15)))
    drone = plain(view.drone(fleet.snapshot("1"), TeleopConfig())).splitlines()
    assert drone[1:7] == KNOWN_READINGS
    assert drone[7] == "over pad m3   x +12   y -4   z +81 cm   mpry +1° -2° -15°"
    fleet.on_state(known_frame(seq=8, mid=-2, pad_x=-200, pad_y=-200, pad_z=-200, mpry=(0, 0, 0)))
    drone = plain(view.drone(fleet.snapshot("1"), TeleopConfig())).splitlines()
    assert drone[7] == "mid -2: pad detection off (mon turns it on)"
