"""Fleet missions with the whole stack as processes: router, sim, driver (its guard on a map), twin, mission.

Three drones stand 1.5 m apart on the map (the guard's separation is 1 m). One
mission flies to the end, started with `tello-cli mission run --wait`; one
loses drone 2's link (the sim drops its replies) and the fleet hovers while the
driver lands drone 2; one is aborted with `tello-cli mission abort`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.client import run as cli
from common.missionfile import load_mission, run_payload
from common.models import Event, MissionStatus, SimFaults
from common.session import put_bytes
from tests.support import (
    Collector,
    Processes,
    Stack,
    client_config,
    start_router,
    stopped_at_the_end,
    wait_until,
)

pytestmark = pytest.mark.timeout(150)

IDS = ("1", "2", "3")
STARTS = {"1": (0.0, 1.5), "2": (0.0, 0.0), "3": (0.0, -1.5)}
GRACE_S = 2.0  # the driver's deadman lands a hovering drone this long after its last controller left


def map_file(path: Path) -> Path:
    fence = [[[-2.0, -4.0], [4.0, -4.0], [4.0, 4.0], [-2.0, 4.0], [-2.0, -4.0]]]
    features: list[dict[str, object]] = [
        {
            "type": "Feature",
            "id": "hall",
            "properties": {"kind": "fence", "floor": 0.0, "ceiling": 2.5},
            "geometry": {"type": "Polygon", "coordinates": fence},
        }
    ]
    for drone, (x, y) in STARTS.items():
        features.append(
            {
                "type": "Feature",
                "properties": {"kind": "start", "drone": drone},
                "geometry": {"type": "Point", "coordinates": [x, y]},
            }
        )
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


class Fleet:
    def __init__(self, procs: Processes, tmp: Path):
        self.endpoint = start_router(procs)
        self.session = zenoh.open(client_config(self.endpoint))
        self.tmp = tmp
        world = str(map_file(tmp / "hall.geojson"))
        config = {
            "sim": {"map": world},
            "twin": {"map": world},
            # A move whose answer never comes fails after 1 s + its flight time; three 0.5 s probes lose the link.
            "driver": {"map": world, "timeout_short_s": 0.5, "timeout_move_s": 1.0, "grace_s": GRACE_S},
        }
        self.stack = Stack.start(procs, self.endpoint, ids=IDS, config=config, session=self.session, tmp=tmp)
        self.stack.start_sim()
        self.stack.start_driver()
        self.stack.service("twin")
        self.stack.service("mission")
        self.status = Collector(self.session, keys.mission_status(), MissionStatus)
        self.wait_ready()

    def wait_ready(self) -> None:
        """Every drone on the ground with its link up and a fresh twin pose, and the mission service idle."""
        for i in IDS:
            probe = self.stack.probe(i)
            probe.wait_landed(30.0)
            wait_until(probe.link_up, 15.0, interval=0.2, what=f"drone {i}'s link up")
            wait_until(probe.fresh_pose, 15.0, interval=0.2, what=f"a fresh twin pose of drone {i}")
        wait_until(
            lambda: (s := self.mission_status()) is not None and s.state != "running",
            20.0,
            what="mission idle",
        )

    def mission_status(self) -> MissionStatus | None:
        for reply in self.session.get(keys.mission_status(), timeout=1.0):
            if reply.ok is not None:
                return MissionStatus.model_validate_json(reply.ok.payload.to_bytes())
        return None

    def write(self, name: str, text: str) -> Path:
        path = self.tmp / name
        path.write_text(text)
        return path

    def mission_events(self, drone: str, run: int) -> list[Event]:
        prefix = f"mission-{run}-"
        return [e for e in self.stack.events[drone].snapshot() if str(e.token or "").startswith(prefix)]

    def close(self) -> None:
        self.status.close()
        self.stack.close()
        self.session.close()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    base = tmp_path_factory.mktemp("mission-e2e")
    with stopped_at_the_end(base) as procs:
        f = Fleet(procs, base)
        try:
            yield f
        finally:
            f.close()


def stop_sent(fleet: Fleet, drone: str, after: float) -> Event:
    """The driver's `sent` of the mission's `stop` to `drone`, at most 0.5 s before `after` or later."""
    return fleet.stack.events[drone].wait_for(
        lambda e: e.type == "sent" and e.cmd == "stop" and e.source == "mission" and e.t >= after - 0.5,
        5.0,
        f"stop sent to drone {drone}",
    )


def step_of(event: Event) -> int:
    return int(str(event.token).split("-")[2])


def test_a_three_drone_mission_flies_every_step_together_to_the_end(
    fleet: Fleet, capsys: pytest.CaptureFixture[str]
) -> None:
    fleet.wait_ready()
    path = fleet.write(
        "square.toml",
        'name = "square"\n[drones]\n'
        '1 = ["forward 50", "left 30"]\n'
        '2 = ["forward 50", "hover 1"]\n'
        '3 = ["up 30", "back 30"]\n',
    )
    assert cli(["--zenoh", fleet.endpoint, "mission", "run", str(path), "--wait"]) == 0
    lines = [MissionStatus.model_validate_json(line) for line in capsys.readouterr().out.splitlines()]
    assert [s.state for s in lines] == ["running", "done"]
    end = lines[-1]
    assert end.name == "square" and end.drones == IDS and end.step == 3 and end.steps == 2

    moved = {"1": (0.5, 0.3), "2": (0.5, 0.0), "3": (-0.3, 0.0)}
    for i in IDS:
        fleet.stack.probe(i).wait_landed(15.0)
        truth = fleet.stack.probe(i).last_truth()
        want = (STARTS[i][0] + moved[i][0], STARTS[i][1] + moved[i][1])
        assert math.dist((truth.x, truth.y), want) < 0.1, (i, truth, want)

    # Each step began only after every drone had finished the one before: the driver accepted no
    # command of step k before the last `ok` of step k-1, whichever drone it came from.
    events = [e for i in IDS for e in fleet.mission_events(i, end.run)]
    for k in (1, 2, 3):
        last_ok = max(e.t for e in events if e.type == "answered" and step_of(e) == k - 1)
        first = min(e.t for e in events if e.type == "accepted" and step_of(e) == k)
        assert first >= last_ok, (k, first, last_ok)
    assert {e.cmd for e in events if e.type == "accepted" and step_of(e) == 0} == {"takeoff"}
    assert all(e.source == "mission" for e in events if e.type == "accepted")
    # The mission held a controller token per drone while it flew, and none after.
    for i in IDS:
        wait_until(
            lambda i=i: (s := fleet.stack.status(i)) is not None and "mission" not in s.controllers,
            5.0,
            what=f"drone {i}'s mission token released",
        )


def test_a_drone_losing_its_link_stops_the_mission_the_fleet_hovers_and_the_lost_one_lands(
    fleet: Fleet,
) -> None:
    fleet.wait_ready()
    mission = load_mission(
        fleet.write(
            "lost.toml",
            'name = "lost"\n[drones]\n'
            + "".join(f'{i} = ["hover 3", "forward 50", "back 50"]\n' for i in IDS),
        )
    )
    before = len(fleet.status.snapshot())
    try:
        put_bytes(fleet.session, keys.mission_control(), run_payload(mission))
        running = fleet.status.wait_for(
            lambda s: s.name == "lost" and s.state == "running" and s.step == 1, 40.0, "step 1 (the hover)"
        )
        fleet.stack.fault(SimFaults(drop_replies=1.0), drone="2")
        aborted = wait_until(
            lambda: next((s for s in fleet.status.snapshot()[before:] if s.state == "aborted"), None),
            30.0,
            what="the mission aborted",
        )
        assert aborted.run == running.run
        assert aborted.reason is not None and aborted.reason.startswith("step 2: drone 2: "), aborted.reason
        t_abort = aborted.t

        # The others were sent `stop` by the mission and hover; the driver lands drone 2 (lost link).
        for i in ("1", "3"):
            probe = fleet.stack.probe(i)
            stop_sent(fleet, i, t_abort)
            hover = probe.hover_after(t_abort, 10.0)
            assert hover.flying and hover.z > 0.5
        lost = fleet.stack.probe("2")
        lost.wait_event(20.0, "drone 2's link lost", type="link", state="lost")
        lost.wait_event(
            5.0, "drone 2 landed by the driver", type="failsafe", action="land", reason="link_lost"
        )
        lost.wait_landed(20.0)
        # Drones 1 and 3 hovered on: nothing of the mission's after the stop, until their deadman lands them.
        for i in ("1", "3"):
            after = [
                e
                for e in fleet.mission_events(i, aborted.run)
                if e.type == "accepted" and e.t > t_abort + 0.5
            ]
            assert after == [], after
            fleet.stack.probe(i).wait_landed(GRACE_S + 15.0)
    finally:
        fleet.stack.fault(SimFaults(clear=True), drone="2")


def test_tello_cli_aborts_a_running_mission_and_the_fleet_hovers(
    fleet: Fleet, capsys: pytest.CaptureFixture[str]
) -> None:
    fleet.wait_ready()
    path = fleet.write(
        "long.toml", 'name = "long"\n[drones]\n' + "".join(f'{i} = ["hover 30"]\n' for i in IDS)
    )
    assert cli(["--zenoh", fleet.endpoint, "mission", "run", str(path)]) == 0
    running = MissionStatus.model_validate_json(capsys.readouterr().out.splitlines()[-1])
    fleet.status.wait_for(lambda s: s.run == running.run and s.step == 1, 40.0, "step 1 (the hover)")
    assert cli(["--zenoh", fleet.endpoint, "mission", "run", str(path)]) == 1  # one mission at a time
    assert "mission long is running (step 1); `tello-cli mission abort` it first" in capsys.readouterr().err
    assert cli(["--zenoh", fleet.endpoint, "mission", "abort"]) == 0
    aborted = fleet.status.wait_for(lambda s: s.run == running.run and s.state == "aborted", 10.0, "aborted")
    assert aborted.reason == "aborted by a client at step 1"
    for i in IDS:
        probe = fleet.stack.probe(i)
        stop_sent(fleet, i, aborted.t)
        assert probe.hover_after(aborted.t, 10.0).z > 0.5
    assert cli(["--zenoh", fleet.endpoint, "mission", "status"]) == 0
    assert MissionStatus.model_validate_json(capsys.readouterr().out.splitlines()[-1]).state == "aborted"
    for i in IDS:  # nobody took over: each driver's deadman lands its drone
        fleet.stack.probe(i).wait_landed(GRACE_S + 15.0)
