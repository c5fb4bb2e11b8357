"""Services killed outright while the drone flies: the twin, then the driver.

The twin's recording is flushed line by line, so a SIGKILL loses at most the
line being written; a restarted twin picks the pose up again. With the
driver dead, the drone's own no-command watchdog lands it (shortened here to
4 s through the sim's config, 15 s on a real Tello); a new driver takes the
link over and publishes state again.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from common.models import FlightState
from services.twin.recording import load_command_log, load_trajectory
from tests.support import Probe, Stack, wait_until

WATCHDOG_S = 4.0


@pytest.mark.timeout(90)
def test_killed_twin_and_driver_while_flying_lose_nothing_and_the_drone_lands_by_itself(
    procs, router, zsession, tmp_path
):
    stack = Stack.start(
        procs,
        router,
        tmp=tmp_path,
        config={
            "sim": {"watchdog_s": WATCHDOG_S},
            "driver": {"keepalive_s": 1.0},  # well below the shortened watchdog
        },
    )
    stack.service("sim")
    stack.service("driver")
    twin = stack.service("twin")
    watch = Probe(zsession)
    watch.take_off()
    started = watch.events.wait_for(
        lambda e: e.type == "recording" and e.action == "start", 5.0, "recording started"
    )
    recording = Path(str(started.reason))
    t0 = time.time()
    watch.put("forward 100")
    watch.answered("forward 100", t0, 10.0)
    # The twin settles on the state frames after the answer, ten a second: hovering, as its last row must be.
    wait_until(
        lambda: (p := watch.pose()) is not None and p.flight_state is FlightState.HOVERING,
        5.0,
        interval=0.1,
        what="the twin seeing the drone hover",
    )

    # The twin dies mid-flight: its files hold every frame up to the kill and load as they are.
    before_kill = time.time()  # the kill lies between the two stamps, however the test is scheduled
    twin.signal(signal.SIGKILL)
    killed = time.time()
    twin.popen.wait(5)
    rows = load_trajectory(recording)
    assert len(rows) > 20
    assert before_kill - 0.5 < rows[-1].t <= killed
    assert rows[-1].x == pytest.approx(watch.last_truth().x, abs=0.1)
    assert rows[-1].flight_state is FlightState.HOVERING
    logged = load_command_log(Path(str(recording).replace("-trajectory.csv", "-commands.csv")))
    assert ("answered", "forward 100") in [(r.event, r.cmd) for r in logged]

    # A new twin picks the pose up at once (height from the state; x from its own start) and records anew.
    restarted = time.time()
    stack.service("twin")
    pose = wait_until(watch.fresh_pose, 15.0, interval=0.2, what="a fresh pose from the new twin")
    assert pose.t > restarted and pose.z == pytest.approx(watch.last_truth().z, abs=0.1)
    again = watch.events.wait_for(
        lambda e: e.type == "recording" and e.action == "start" and e.t > restarted,
        5.0,
        "the new twin records",
    )
    assert again.reason != started.reason
    assert load_trajectory(recording) == rows  # the old recording is left as it was

    # The driver dies: nothing commands the drone any more, and its own watchdog lands it.
    driver = stack.running["driver"]
    killed = time.time()
    driver.signal(signal.SIGKILL)
    landing = watch.truth.wait_for(
        lambda s: s.t > killed and s.flight_state is FlightState.LANDING,
        WATCHDOG_S + 4.0,
        "the watchdog's landing",
    )
    assert landing.t - killed > WATCHDOG_S - 1.5  # the watchdog's, not anything sooner
    watch.landed_after(landing.t, 5.0)

    # A new driver takes the link over: state flows again, and it flies.
    restarted = time.time()
    stack.service("driver")
    wait_until(watch.link_up, 15.0, interval=0.2, what="new driver link up")
    frame = watch.state.wait_for(lambda f: f.recv_time > restarted, 5.0, "state from the new driver")
    assert frame.h < 10
    watch.take_off()
    t0 = time.time()
    watch.put("land")
    watch.answered("land", t0, 10.0)
    assert not stack.exited(), stack.exited()
    watch.close()
