"""The client API against the sim through a real router: every kind of outcome, tokens, streams, fleets, djitellopy."""

from __future__ import annotations

import asyncio
import json
import os
import random
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from common.models import FlightState, SimFaults, SimTruth
from tello_twin import (
    AsyncDrone,
    CommandFailed,
    CommandRejected,
    CommandTimeout,
    Drone,
    FailsafeInProgress,
    Fleet,
    LinkLost,
    NoDriver,
    TelloTwinError,
)
from tests.client.conftest import CAMERA, IDS, ClientStack
from tests.support import ROOT, wait_until


def drone(cstack: ClientStack, drone_id: str) -> Drone:
    return Drone(drone_id, connection=cstack.conn)


def truth_now(cstack: ClientStack, drone_id: str) -> SimTruth:
    """The drone's truth as it is now, not the last one received, which may be from before a call returned."""
    return cstack.stack.probe(drone_id).truth_now()


def in_air(cstack: ClientStack, drone_id: str) -> bool:
    t = truth_now(cstack, drone_id)
    return t.flying and t.z > 0.7


def landed(cstack: ClientStack, drone_id: str) -> bool:
    t = cstack.stack.truth[drone_id].last()
    return bool(t and not t.flying)


@pytest.mark.timeout(60)
def test_reads_answer_typed_values_and_moves_return_once_flown(cstack: ClientStack) -> None:
    d = drone(cstack, "1")
    battery = d.battery()
    assert isinstance(battery, int) and battery == d.state().bat
    assert d.speed() == 100.0 and isinstance(d.time(), int) and d.sn().startswith("0TQSIM")
    assert d.takeoff() is None
    assert in_air(cstack, "1")
    x0 = cstack.truth("1").x
    assert d.forward(50) is None
    assert truth_now(cstack, "1").x - x0 == pytest.approx(0.5, abs=0.1)  # returned after the move, not before
    assert d.rc(0, 0, 0, 0) is None
    assert d.send("cw 90") is None
    assert d.flight_state() in set(FlightState)
    assert d.status().flying
    d.land()
    wait_until(lambda: landed(cstack, "1"), 10.0, what="drone 1 landed")


@pytest.mark.timeout(60)
def test_rejected_and_failed_carry_the_drivers_reason(cstack: ClientStack) -> None:
    d = drone(cstack, "1")
    with pytest.raises(CommandRejected, match="wifi is not forwarded"):
        d.set_wifi("net", "secret")
    with pytest.raises(CommandRejected, match="out of range 20..500") as local:
        d.forward(5)  # refused before it is sent
    assert local.value.cmd == "forward 5"
    with pytest.raises(CommandFailed) as failed:
        d.forward(50)  # on the ground: the sim answers `error Motor stop`
    assert failed.value.reason == "drone answered 'error Motor stop'" and failed.value.drone_id == "1"
    assert isinstance(failed.value, TelloTwinError)


@pytest.mark.timeout(30)
def test_no_driver_fails_at_once(cstack: ClientStack) -> None:
    with pytest.raises(NoDriver, match="no driver serves drone 42"):
        drone(cstack, "42").battery()


@pytest.mark.timeout(60)
def test_a_failsafe_landing_refuses_commands_and_says_why(cstack: ClientStack) -> None:
    d = drone(cstack, "2")
    d.takeoff()
    with d.events() as events:
        cstack.stack.fault(SimFaults(battery=4.0), drone="2")
        next(e for e in events if e.type == "failsafe" and e.action == "land")
    with pytest.raises(FailsafeInProgress, match=r"fail-safe landing in progress \(battery critical"):
        d.forward(50)
    wait_until(lambda: landed(cstack, "2"), 10.0, what="drone 2 landed")
    cstack.stack.fault(SimFaults(battery=90.0), drone="2")


@pytest.mark.timeout(60)
def test_lost_link_is_link_lost(cstack: ClientStack) -> None:
    d = drone(cstack, "3")
    cstack.stack.fault_applied(SimFaults(drop_replies=1.0), drone="3")  # before the read it must drop
    try:
        with pytest.raises(LinkLost, match="no answer after 3 tries"):
            d.battery()
        with pytest.raises(LinkLost, match="link lost"):
            d.takeoff()
    finally:
        cstack.stack.fault(SimFaults(clear=True), drone="3")
    wait_until(lambda: d.status().link == "up", 10.0, what="drone 3's link back")


@pytest.mark.timeout(60)
def test_a_call_without_an_outcome_in_time_times_out_and_its_late_answer_reaches_no_one(
    cstack: ClientStack,
) -> None:
    hasty = Drone("3", connection=cstack.conn, timeout=0.2)
    cstack.stack.fault_applied(SimFaults(reply_delay_s=0.6), drone="3")  # late, within the driver's 1 s
    try:
        with hasty.events() as events:
            with pytest.raises(CommandTimeout, match=r"battery\?: no outcome within 0\.2 s"):
                hasty.battery()
            late = next(e for e in events if e.type == "answered")

            async def read() -> object:
                return await AsyncDrone("3", connection=cstack.conn, timeout=0.2).battery()

            with pytest.raises(CommandTimeout, match=r"no outcome within 0\.2 s"):
                asyncio.run(read())
            next(e for e in events if e.type == "answered")  # the async read's late answer
    finally:
        cstack.stack.fault(SimFaults(clear=True), drone="3")
    answer = drone(cstack, "3").call("battery?")
    assert answer.token != late.token and int(answer.reply or "") >= 0


@pytest.mark.timeout(60)
def test_the_with_block_holds_a_controller_token_and_releases_it(cstack: ClientStack) -> None:
    with drone(cstack, "4") as d:
        assert wait_until(
            lambda: d.controller in d.status().controllers, 5.0, what="token seen by the driver"
        )
    wait_until(lambda: d.controller not in d.status().controllers, 5.0, what="token released")


@pytest.mark.timeout(90)
def test_a_script_killed_while_flying_is_landed_by_the_deadman(cstack: ClientStack) -> None:
    script = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "client" / "hold_and_fly.py"), "5", cstack.router],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        assert script.stdout is not None
        assert script.stdout.readline().strip() == b"flying"
        assert in_air(cstack, "5")
        d = drone(cstack, "5")
        with d.events() as events:
            os.kill(script.pid, signal.SIGKILL)
            hover = next(e for e in events if e.type == "failsafe")
            land = next(e for e in events if e.type == "failsafe")
        assert (hover.action, hover.reason) == ("hover", "controller lost")
        assert land.action == "land" and land.reason.startswith("controller lost")
        wait_until(lambda: landed(cstack, "5"), 15.0, what="drone 5 landed by the deadman")
    finally:
        if script.poll() is None:
            script.kill()
        script.wait(5)


@pytest.mark.timeout(60)
def test_poses_stream_is_bounded_and_ends(cstack: ClientStack) -> None:
    d = drone(cstack, "6")
    with d.poses(maxlen=3) as poses:
        first = next(iter(poses))
        assert first.id == "6"
        wait_until(lambda: poses.dropped > 0, 5.0, what="an unread stream dropping its oldest")
        got = [next(poses) for _ in range(3)]
        assert [p.seq for p in got] == sorted(p.seq for p in got)  # oldest dropped, order kept
    assert list(poses) == []  # closed: the loop ends
    assert list(drone(cstack, "42").states(idle_timeout=0.3)) == []  # nothing arrives: ends after the timeout


@pytest.mark.timeout(60)
def test_frames_are_the_decoded_camera_bounded_and_end_when_closed(cstack: ClientStack) -> None:
    with drone(cstack, "4") as d, d.frames(maxlen=2, idle_timeout=10.0) as frames:
        d.streamon()
        first = next(frames)
        assert first.id == "4" and first.image.dtype == np.uint8
        assert first.image.shape == (CAMERA[1], CAMERA[0], 3)
        assert first.image.std() > 5  # the rendered scene, not a blank picture
        wait_until(lambda: frames.dropped > 0, 5.0, what="an unread frames stream dropping its oldest")
        got = [next(frames) for _ in range(2)]
        assert first.seq < got[0].seq < got[1].seq  # oldest dropped, order kept
        d.streamoff()
    assert list(frames) == []  # closed: the loop ends


@pytest.mark.timeout(60)
def test_async_drone_reads_and_streams(cstack: ClientStack) -> None:
    async def main() -> tuple[int, list[int], object]:
        async with AsyncDrone("6", connection=cstack.conn) as d:
            battery, speed = await asyncio.gather(d.battery(), d.speed())
            assert speed == 100.0
            seqs = []
            async for frame in d.states():
                seqs.append(frame.seq)
                if len(seqs) == 3:
                    break
            pose = await d.pose()
            return battery, seqs, pose

    battery, seqs, pose = asyncio.run(main())
    assert isinstance(battery, int) and seqs == sorted(seqs) and len(set(seqs)) == 3
    assert pose.id == "6"  # type: ignore[attr-defined]


@pytest.mark.timeout(60)
def test_ten_concurrent_callers_each_get_their_own_answer(cstack: ClientStack) -> None:
    for k, i in enumerate(IDS):
        cstack.stack.fault(SimFaults(battery=float(50 + k)), drone=i)
    expected = {i: 50 + k for k, i in enumerate(IDS)}
    wait_until(
        lambda: all(drone(cstack, i).state().bat == b for i, b in expected.items()), 5.0, what="batteries set"
    )
    wrong: list[str] = []
    start = threading.Barrier(len(IDS))

    def caller(i: str) -> None:
        d = drone(cstack, i)
        start.wait()
        for _ in range(8):
            name = random.choice(["battery?", "speed?", "sn?"])
            event = d.call(name)
            value = d.battery() if name == "battery?" else None
            if event.cmd != name or event.token is None:
                wrong.append(f"{i}: {name} got {event}")
            if value is not None and value != expected[i]:
                wrong.append(f"{i}: battery {value}, not {expected[i]}")
            if name == "sn?" and not (event.reply or "").endswith(f"{int(i):08d}"):
                wrong.append(f"{i}: sn {event.reply}")

    threads = [threading.Thread(target=caller, args=(i,)) for i in IDS]
    for t in threads:
        t.start()
    for t in threads:
        t.join(50)
    assert wrong == []
    for i in IDS:
        cstack.stack.fault(SimFaults(battery=90.0), drone=i)


@pytest.mark.timeout(90)
def test_a_fleet_of_five_flies_in_parallel_and_reports_each_outcome(cstack: ClientStack) -> None:
    assert Fleet(connection=cstack.conn).ids == IDS  # the drones that are up, from the driver's tokens
    ids = ["6", "7", "8", "9", "10"]
    with Fleet(ids, connection=cstack.conn) as fleet:
        x0 = {i: cstack.truth(i).x for i in ids}
        assert fleet.parallel(lambda d: d.takeoff()).raise_for_errors().ok
        assert all(in_air(cstack, i) for i in ids)
        moved = fleet.parallel(lambda d: d.forward(50))
        assert moved.ok and list(moved) == ids and all(r.value is None for r in moved.values())
        for i in ids:
            assert truth_now(cstack, i).x - x0[i] == pytest.approx(0.5, abs=0.1)
        batteries = fleet.sequential(lambda d: d.battery())
        assert all(isinstance(v, int) for v in batteries.values_by_id().values())
        bad = fleet.parallel(lambda d: d.forward(5 if d.id == "8" else 20))
        assert set(bad.errors) == {"8"} and isinstance(bad.errors["8"], CommandRejected)
        assert fleet.parallel(lambda d: d.land()).ok
    for i in ids:
        wait_until(lambda i=i: landed(cstack, i), 10.0, what=f"drone {i} landed")


@pytest.mark.timeout(120)
def test_a_djitellopy_script_runs_unchanged_but_for_its_import(cstack: ClientStack) -> None:
    env = {**os.environ, "TELLO_TWIN_ZENOH": cstack.router, "TELLO_TWIN_HOSTS": "192.168.10.1=7"}
    x0 = cstack.truth("7").x
    run = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "client" / "djitellopy_script.py")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        timeout=100,
    )
    out = run.stdout.decode()
    assert run.returncode == 0, out + run.stderr.decode()
    values = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
    assert int(values["battery"]) == int(values["query_battery"])
    assert int(values["height"]) >= 70 and int(values["landed_height"]) <= 10
    assert values["query_speed"] == "50" and values["sdk"] == "20" and values["sn"].endswith("00000007")
    assert values["no_stream"].startswith("Failed to grab video frames")  # before streamon, as djitellopy
    assert json.loads(values["frame_shape"]) == [CAMERA[1], CAMERA[0], 3]  # RGB, height x width
    assert float(values["frame_std"]) > 5  # a picture of the scene, not the black placeholder
    assert set(eval(values["attitude"])) == {"pitch", "roll", "yaw"}  # noqa: S307 (our own script's dict)
    assert cstack.truth("7").x != pytest.approx(x0, abs=0.2)  # it flew


def tello_cli(router: str, *argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "common.client", "--zenoh", router, *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )


@pytest.mark.timeout(60)
def test_tello_cli_send_waits_prints_the_outcome_and_fails_non_zero(cstack: ClientStack) -> None:
    read = tello_cli(cstack.router, "send", "9", "battery?")
    assert read.returncode == 0 and int(read.stdout.strip()) == drone(cstack, "9").state().bat
    refused = tello_cli(cstack.router, "send", "9", "wifi", "net", "secret")
    assert refused.returncode == 1 and "rejected: wifi is not forwarded" in refused.stderr
    failed = tello_cli(cstack.router, "send", "9", "forward", "50")
    assert failed.returncode == 1 and "failed: drone answered 'error Motor stop'" in failed.stderr
    nobody = tello_cli(cstack.router, "send", "42", "battery?")
    assert nobody.returncode == 1 and "no driver serves drone 42" in nobody.stderr
    fire = tello_cli(cstack.router, "send", "9", "battery?", "--no-wait")
    assert fire.returncode == 0 and fire.stdout == ""
