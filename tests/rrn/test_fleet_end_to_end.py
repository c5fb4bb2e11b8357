"""One rrn command flies drone 1's route on drones 2 and 3 at once, each from where it stands, on the
whole stack (router, sim, driver, twin, rrn as processes; the room map puts the drones 1 m apart)."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.models import Command, Event, Pose, RrnRoute, RrnStatus
from common.session import put_msg
from tests.support import Collector, Processes, client_config, private_loopback_base, start_router, wait_until

pytestmark = pytest.mark.timeout(150)

IDS = ("1", "2", "3")
ROOM = Path(__file__).resolve().parents[2] / "deploy" / "room.geojson"


class Fleet:
    def __init__(self, procs: Processes, routes: Path):
        endpoint = start_router(procs)
        sim_base, local_base = private_loopback_base(), private_loopback_base()
        z = ("--zenoh", endpoint)
        ids = ("--id", *IDS)
        procs.service("services.sim", *ids, "--ip", sim_base, "--no-noise", "--map", str(ROOM), *z)
        procs.service("services.driver", *ids, "--drone-ip", sim_base, "--local-ip", local_base, *z)
        procs.service(
            "services.twin", *ids, "--record-dir", str(routes.parent / "rec"), "--map", str(ROOM), *z
        )
        procs.service("services.rrn", *ids, "--routes-dir", str(routes), *z)
        self.session = s = zenoh.open(client_config(endpoint))
        self.status = {i: Collector(s, keys.rrn_status(i), RrnStatus) for i in IDS}
        self.routes = {i: Collector(s, keys.rrn_route(i), RrnRoute) for i in IDS}
        self.events = {i: Collector(s, keys.events(i), Event) for i in IDS}
        self.poses = {i: Collector(s, keys.twin_pose(i), Pose) for i in IDS}
        self.tokens = itertools.count()
        # The test is every drone's pilot and holds its controller token, as teleop does.
        self.pilot = [s.liveliness().declare_token(keys.alive_control(i, "test-pilot")) for i in IDS]
        wait_until(lambda: list(s.liveliness().get(keys.alive("3", "rrn"), timeout=1.0)), 20, what="rrn")
        for i in IDS:
            wait_until(
                lambda i=i: (p := self.poses[i].last()) is not None and not p.stale, 20, what=f"pose {i}"
            )

    def fly(self, drone: str, text: str) -> None:
        token = f"pilot-{next(self.tokens)}"
        put_msg(self.session, keys.cmd(drone), Command.from_text(text, source="pilot", token=token))
        outcome = self.events[drone].wait_for(
            lambda e: e.token == token and e.type in ("answered", "failed", "rejected"),
            20,
            f"{drone}: {text}",
        )
        assert outcome.type == "answered" and outcome.reply == "ok", outcome

    def control(self, drone: str, text: str) -> None:
        self.session.put(keys.rrn_control(drone), text)

    def where(self, drone: str) -> Pose:
        p = self.poses[drone].last()
        assert p is not None
        return p

    def close(self) -> None:
        for token in self.pilot:
            token.undeclare()
        self.session.close()


def test_one_command_repeats_a_route_on_two_drones_each_from_its_own_pose_each_aborting_alone(
    procs: Processes, tmp_path: Path
):
    fleet = Fleet(procs, tmp_path / "routes")
    try:
        for i in IDS:
            fleet.fly(i, "takeoff")
        fleet.control("1", "record lap")
        fleet.status["1"].wait_for(lambda s: s.state == "recording", 5, "recording")
        for text in ("forward 50", "cw 90", "forward 50"):
            fleet.fly("1", text)
        time.sleep(1.0)
        fleet.control("1", "stop")
        fleet.status["1"].wait_for(lambda s: s.state == "idle" and s.steps == 3, 5, "route recorded")
        time.sleep(1.0)  # twin poses settle after takeoff
        starts = {i: fleet.where(i) for i in ("2", "3")}
        assert abs(starts["2"].y - starts["3"].y) > 0.8  # the map's starts: not the route's own start

        t0 = time.time()
        fleet.control("1", "repeat lap closed on 2 3")
        for i in ("2", "3"):
            fleet.status[i].wait_for(lambda s: s.state == "repeating" and s.t >= t0, 5, f"{i} repeating")
        fleet.control("3", "abort")
        aborted = fleet.status["3"].wait_for(lambda s: s.state == "aborted" and s.t >= t0, 10, "3 aborted")
        assert "abort on rrn/control" in (aborted.reason or "")
        done = fleet.status["2"].wait_for(
            lambda s: s.state in ("done", "aborted") and s.t >= t0, 90, "2 ends"
        )
        assert done.state == "done", done.reason

        time.sleep(1.0)
        end, start = fleet.where("2"), starts["2"]
        # Drone 1 flew 0.5 m forward, turned right and flew 0.5 m: so did drone 2, from its own pose.
        assert math.hypot(end.x - (start.x + 0.5), end.y - (start.y - 0.5)) < 0.2, (start, end)
        assert abs((end.yaw - start.yaw + 90 + 180) % 360 - 180) < 10
        shown = [r for r in fleet.routes["2"].snapshot() if r.t >= t0 and r.points]
        assert shown and shown[0].route == "lap" and shown[0].validation_radius == 0.3
        first = shown[0].points[0]
        assert math.hypot(first.x - start.x, first.y - start.y) < 0.1  # drawn from where drone 2 stood
        assert fleet.status["1"].last() is not None and fleet.status["1"].last().state == "idle"  # type: ignore[union-attr]
        sent_3 = [
            e.cmd
            for e in fleet.events["3"].snapshot()
            if e.type == "accepted" and e.source == "rrn" and e.t >= t0
        ]
        assert sent_3[-1:] == ["stop"]  # drone 3's own abort hovered it
    finally:
        fleet.close()
