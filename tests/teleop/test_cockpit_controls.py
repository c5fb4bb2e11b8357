"""Cockpit controls beyond flying: RRN keys, drone switching, tokens, quitting, no router."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import zenoh

from common import keys
from common.liveliness import alive_keys
from common.models import Command, DriverStatus, Event
from common.session import put_msg
from tests.support import Collector, free_tcp_port, messages, wait_until
from tests.teleop.harness import make_cockpit, run_cockpit, text_of, until


def flying_status(drone_id: str) -> DriverStatus:
    return messages.driver_status(drone_id, battery=70)


@contextmanager
def driver_saying_flying(zsession: zenoh.Session, drone_id: str = "1") -> Iterator[None]:
    """A stand-in driver whose status query says the drone flies."""
    status = flying_status(drone_id)
    queryable = zsession.declare_queryable(
        keys.driver_status(drone_id),
        lambda q: q.reply(keys.driver_status(drone_id), status.model_dump_json().encode()),
    )
    try:
        yield
    finally:
        queryable.undeclare()


async def ask_to_quit_while_flying(pilot, cockpit) -> None:  # type: ignore[no-untyped-def]
    await until(pilot, lambda: cockpit.fleet.flying("1"), 5.0, "driver says flying")
    await pilot.press("ctrl+q")
    assert "land first? y/n" in text_of(cockpit.app, "#confirm")


@pytest.mark.timeout(30)
def test_rrn_keys_put_record_stop_repeat_last_and_abort_on_rrn_control(
    router: str, zsession: zenoh.Session, tmp_path
):
    got: list[str] = []
    sub = zsession.declare_subscriber(
        keys.rrn_control("1"), lambda s: got.append(s.payload.to_bytes().decode())
    )
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        for key in ("o", "delete", "u", "i"):
            await pilot.press(key)
        await until(pilot, lambda: len(got) == 4, 5.0, "four rrn controls")

    try:
        run_cockpit(cockpit, body)
    finally:
        sub.undeclare()
    assert got == ["record", "stop", "repeat last", "abort"]
    assert [(r["kind"], r["command"]) for r in cockpit.log_rows()] == [("rrn", t) for t in got]


@pytest.mark.timeout(30)
def test_tab_switches_drones_and_lets_go_of_the_sticks_of_the_first(
    router: str, zsession: zenoh.Session, tmp_path
):
    one = Collector(zsession, keys.cmd("1"), Command)
    two = Collector(zsession, keys.cmd("2"), Command)
    cockpit = make_cockpit(router, ["1", "2"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("w")
        await pilot.press("tab")
        assert "[reverse b] 2 [/]" in str(cockpit.app.query_one("#header").content)
        assert cockpit.app.query_one("#drone").border_title == "drone 2: its own readings (tello/2/state)"
        await pilot.press("t")
        await pilot.press("1")
        await pilot.press("b")
        await until(
            pilot, lambda: any(c.cmd == "battery?" for c in one.snapshot()), 5.0, "battery? on drone 1"
        )

    run_cockpit(cockpit, body)
    sent_to_one = [c.sdk_text() for c in one.snapshot()]
    assert sent_to_one[-2:] == ["rc 0 0 0 0", "battery?"]  # switching let go of drone 1's stick
    assert set(sent_to_one[:-2]) == {"rc 0 50 0 0"}  # (repeated if a stick tick came before the Tab)
    assert [c.sdk_text() for c in two.snapshot()] == ["takeoff"]


@pytest.mark.timeout(30)
def test_presence_and_controller_tokens_are_held_for_every_id_while_running(
    router: str, zsession: zenoh.Session, tmp_path
):
    cockpit = make_cockpit(router, ["1", "2"], tmp_path)

    def tokens() -> set[str]:
        return alive_keys(zsession, "tello/*/alive/**", timeout=2.0)

    expected = {keys.alive(i, "teleop") for i in ("1", "2")} | {
        keys.alive_control(i, "teleop") for i in ("1", "2")
    }

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await until(pilot, lambda: tokens() == expected, 5.0, "presence and controller tokens")

    run_cockpit(cockpit, body)
    # The tokens' undeclarations reach the router as any message does, a moment after the cockpit closes.
    wait_until(lambda: tokens() == set(), 10.0, what="the tokens gone once the cockpit closed")


@pytest.mark.timeout(30)
def test_quitting_while_flying_asks_and_y_lands_then_quits_once_landed(
    router: str, zsession: zenoh.Session, tmp_path
):
    got = Collector(zsession, keys.cmd("1"), Command)
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await ask_to_quit_while_flying(pilot, cockpit)
        assert app.query_one("#confirm").display
        assert got.snapshot() == []
        await pilot.press("y")
        land = got.wait_for(lambda c: c.cmd == "land", 3.0, "land")
        await pilot.pause(0.5)
        assert app.is_running and "quitting once landed" in text_of(app, "#confirm")
        put_msg(
            zsession,
            keys.events("1"),
            Event(type="answered", id="1", t=time.time(), cmd="land", reply="ok", token=land.token),
        )
        await until(pilot, lambda: not app.is_running, 5.0, "app exit once landed")

    with driver_saying_flying(zsession):
        run_cockpit(cockpit, body)
    assert [c.sdk_text() for c in got.snapshot()] == ["land"]


@pytest.mark.timeout(30)
def test_quitting_while_flying_with_n_sends_nothing(router: str, zsession: zenoh.Session, tmp_path):
    got = Collector(zsession, keys.cmd("1"), Command)
    put_msg(zsession, keys.driver_status("1"), flying_status("1"))
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        for _ in range(40):
            put_msg(zsession, keys.driver_status("1"), flying_status("1"))
            if cockpit.fleet.flying("1"):
                break
            await pilot.pause(0.05)
        await pilot.press("ctrl+c")
        await pilot.press("n")
        await until(pilot, lambda: not cockpit.app.is_running, 5.0, "app exit")

    run_cockpit(cockpit, body)
    time.sleep(0.3)
    assert got.snapshot() == []


@pytest.mark.timeout(30)
def test_rejected_reason_and_failsafe_alarm_are_shown(router: str, zsession: zenoh.Session, tmp_path):
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        put_msg(
            zsession,
            keys.events("1"),
            Event(
                type="rejected",
                id="1",
                t=time.time(),
                cmd="forward 900",
                reason="forward: x=900 out of range 20..500",
            ),
        )
        put_msg(
            zsession,
            keys.events("1"),
            Event(type="failsafe", id="1", t=time.time(), action="land", reason="battery"),
        )
        await until(
            pilot, lambda: "out of range 20..500" in text_of(cockpit.app, "#commands"), 5.0, "rejected reason"
        )
        # The second event comes on the subscriber's thread after the first: the panel may show it a
        # refresh later.
        await until(
            pilot, lambda: "failsafe land battery" in text_of(cockpit.app, "#commands"), 5.0, "failsafe alarm"
        )

    run_cockpit(cockpit, body)


@pytest.mark.timeout(30)
def test_without_a_router_the_cockpit_says_no_link_and_keeps_running(tmp_path):
    cockpit = make_cockpit(f"tcp/127.0.0.1:{free_tcp_port()}", ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await pilot.pause(0.3)
        assert "no link" in text_of(app, "#header") and "no link" in text_of(app, "#link")
        assert "no twin" in text_of(app, "#twin")
        assert "no state frames" in text_of(app, "#drone")
        await pilot.press("t", "w", "u")
        assert "not sent" in text_of(app, "#notice")
        assert app.is_running

    run_cockpit(cockpit, body, connect=False)
    assert cockpit.log_rows() == []


@pytest.mark.timeout(30)
def test_the_emergency_keys_act_while_the_quit_question_is_up(router: str, zsession: zenoh.Session, tmp_path):
    got = Collector(zsession, keys.cmd("1"), Command)
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app = cockpit.app
        await ask_to_quit_while_flying(pilot, cockpit)
        await pilot.press("p")
        await pilot.press("p")  # armed, then sent: as without the question
        got.wait_for(lambda c: c.cmd == "emergency", 3.0, "emergency")
        assert app.is_running and not cockpit.app.confirming_quit

    with driver_saying_flying(zsession):
        run_cockpit(cockpit, body)


@pytest.mark.timeout(30)
def test_help_shows_every_key_at_80x24_and_the_keys_still_fly(router: str, zsession: zenoh.Session, tmp_path):
    from services.teleop.keymap import build_keymap

    got = Collector(zsession, keys.cmd("1"), Command)
    cockpit = make_cockpit(router, ["1"], tmp_path)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("h")
        await pilot.pause(0.2)
        shown = text_of(cockpit.app, "#help")
        region = cockpit.app.query_one("#help").region
        # Every line whole (a wrapped one would make the panel taller) and the panel on the screen.
        assert region.height == len(shown.splitlines()) + 2 and region.bottom <= 24
        for k, _ in build_keymap().help_rows():
            assert k in shown, k
        await pilot.press("t")  # the keys fly meanwhile
        got.wait_for(lambda c: c.cmd == "takeoff", 3.0, "takeoff")

    run_cockpit(cockpit, body, size=(80, 24))
