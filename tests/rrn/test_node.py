"""The rrn service against a real router, with poses and driver events published by the test itself."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
import zenoh

from common import codec, keys
from common.models import Command, Event, FlightState, Pose, RrnStatus
from common.session import put_msg
from services.rrn.route import Pose4
from tests.rrn.helpers import FakeDrone
from tests.support import Collector, Processes, Stack, get_one, messages, wait_alive, wait_until

pytestmark = pytest.mark.timeout(60)


def pose(x: float, y: float, z: float, yaw: float = 0.0, state: FlightState = FlightState.HOVERING) -> Pose:
    return messages.pose("1", x=x, y=y, z=z, yaw=yaw, state=state)


class FakeStack:
    """Plays twin and driver: publishes poses, accepts and answers every command on tello/1/cmd."""

    def __init__(self, session: zenoh.Session):
        self.session = session
        self.pose = pose(0, 0, 0, state=FlightState.STANDBY)
        self.last_put: Pose | None = None
        self.puts_of_last = 0  # how many times in a row `last_put` was put
        self.commands: list[Command] = []
        self.answer = True
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sub = session.declare_subscriber(keys.cmd("1"), self._on_cmd)
        self._thread = threading.Thread(target=self._poses, daemon=True)
        self._thread.start()

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        c = codec.decode_command(sample.payload.to_bytes())
        if not isinstance(c, Command):
            return
        with self._lock:
            self.commands.append(c)
        self.event("accepted", c)
        if c.source == "rrn" and self.answer and c.answered:
            p = self.pose
            drone = FakeDrone(pose=Pose4(p.x, p.y, p.z, p.yaw))
            drone.fly(c)
            q = drone.pose
            self.pose = pose(q.x, q.y, q.z, q.yaw)
            self.event("answered", c, reply="ok")

    def event(self, kind: str, c: Command, reply: str | None = None) -> None:
        put_msg(
            self.session,
            keys.events("1"),
            Event(
                type=kind,
                id="1",
                t=time.time(),
                cmd=c.sdk_text(),
                token=c.token,
                source=c.source,
                reply=reply,
            ),
        )

    def _poses(self) -> None:
        while not self._stop.wait(0.1):
            current = self.pose
            put_msg(self.session, keys.twin_pose("1"), current.model_copy(update={"t": time.time()}))
            self.puts_of_last = self.puts_of_last + 1 if current is self.last_put else 1
            self.last_put = current

    def move_to(self, where: Pose) -> None:
        """Stand at `where` from now on, and return once poses there have been put for 0.2 s: rrn has
        taken one in before what the test puts next (it comes on another subscriber's thread)."""
        self.pose = where
        wait_until(lambda: self.last_put is where and self.puts_of_last >= 3, 5, what="the new pose put")

    def sent_by_rrn(self) -> list[str]:
        with self._lock:
            return [c.sdk_text() for c in self.commands if c.source == "rrn"]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self._sub.undeclare()


@pytest.fixture
def stack(zsession: zenoh.Session):
    s = FakeStack(zsession)
    yield s
    s.close()


def start_rrn(procs: Processes, router: str, session: zenoh.Session, tmp_path: Path, *ids: str) -> Path:
    """rrn for drones `ids` (drone 1 by default) as run_all.sh starts it, waited for until each drone's
    presence token is up; returns its routes directory."""
    stack = Stack.start(procs, router, ("rrn",), ids or ("1",), tmp=tmp_path)
    wait_alive(session, stack.ids, "rrn", timeout=15.0)
    return stack.routes_dir


def status_now(session: zenoh.Session, drone_id: str = "1") -> RrnStatus:
    return get_one(session, keys.rrn_status(drone_id), RrnStatus)[0]


def record_route(session: zenoh.Session, stack: FakeStack, status: Collector) -> None:
    for _ in range(20):  # the first poses may not have reached rrn yet
        before = len(status.snapshot())
        session.put(keys.rrn_control("1"), "record")
        wait_until(lambda: len(status.snapshot()) > before, 5, what="status after record")
        if status.last().state == "recording":
            break
        time.sleep(0.2)
    for text, after in [
        ("takeoff", pose(0, 0, 0.8)),
        ("forward 50", pose(0.5, 0, 0.8)),
        ("cw 90", pose(0.5, 0, 0.8, -90)),
    ]:
        session.put(keys.cmd("1"), text)
        wait_until(lambda: stack.commands and stack.commands[-1].sdk_text() == text, 3, what=text)
        time.sleep(0.3)
        stack.move_to(after)
    session.put(keys.rrn_control("1"), "stop")
    status.wait_for(lambda s: s.state == "idle" and s.steps == 3, 5, "route recorded")


def test_a_recorded_route_is_listed_and_repeated_with_the_controller_token(
    procs: Processes, router: str, zsession: zenoh.Session, stack: FakeStack, tmp_path: Path
):
    status = Collector(zsession, keys.rrn_status("1"), RrnStatus)
    start_rrn(procs, router, zsession, tmp_path)
    record_route(zsession, stack, status)

    replies = list(zsession.get(keys.rrn_routes("1"), timeout=3.0))
    routes = json.loads(replies[0].ok.payload.to_bytes())
    assert len(routes) == 1 and routes[0]["commands"] == 3 and routes[0]["start"]["state"] == "ground"

    stack.move_to(pose(0, 0, 0, state=FlightState.STANDBY))
    controllers: list[str] = []
    zsession.liveliness().declare_subscriber(
        keys.alive_control_all("1"), lambda s: controllers.append(f"{s.kind} {s.key_expr}")
    )
    time.sleep(0.3)
    zsession.put(keys.rrn_control("1"), json.dumps({"action": "repeat", "route": "last", "mode": "open"}))
    done = status.wait_for(lambda s: s.state in ("done", "aborted"), 30, "repeat finished")
    assert done.state == "done", done.reason
    assert stack.sent_by_rrn() == ["takeoff", "forward 50", "cw 90"]
    wait_until(lambda: len(controllers) >= 2, 5, what="controller token up and down")
    assert "PUT" in controllers[0] and "DELETE" in controllers[-1]
    assert controllers[0].endswith("tello/1/alive/control/rrn")
    assert status_now(zsession).state == "done"


def test_a_repeat_far_from_the_start_is_refused_with_a_reason_and_an_event(
    procs: Processes, router: str, zsession: zenoh.Session, stack: FakeStack, tmp_path: Path
):
    status = Collector(zsession, keys.rrn_status("1"), RrnStatus)
    events = Collector(zsession, keys.events("1"), Event)
    start_rrn(procs, router, zsession, tmp_path)
    record_route(zsession, stack, status)
    stack.move_to(pose(2.0, 0, 0, state=FlightState.STANDBY))
    zsession.put(keys.rrn_control("1"), "repeat last")
    refused = status.wait_for(
        lambda s: s.state == "refused" and "repeat" in (s.reason or ""), 5, "repeat refused"
    )
    assert "2.00 m from the route's start" in (refused.reason or "")
    events.wait_for(
        lambda e: e.type == "rrn" and e.action == "refused" and "2.00 m" in (e.reason or ""),
        5,
        "refused event",
    )
    assert stack.sent_by_rrn() == []


def test_a_pilot_command_during_a_repeat_aborts_it(
    procs: Processes, router: str, zsession: zenoh.Session, stack: FakeStack, tmp_path: Path
):
    status = Collector(zsession, keys.rrn_status("1"), RrnStatus)
    start_rrn(procs, router, zsession, tmp_path)
    record_route(zsession, stack, status)
    stack.answer = False  # the takeoff never finishes, so the repeat is surely running
    stack.move_to(pose(0, 0, 0, state=FlightState.STANDBY))
    zsession.put(keys.rrn_control("1"), "repeat last closed")
    status.wait_for(lambda s: s.state == "repeating", 5, "repeating")
    put_msg(zsession, keys.cmd("1"), Command(cmd="land", source="teleop"))
    aborted = status.wait_for(lambda s: s.state == "aborted", 5, "aborted")
    assert "pilot command 'land'" in (aborted.reason or "")
    assert stack.sent_by_rrn() == ["takeoff"]


def test_a_corrupted_route_is_refused_with_its_line_and_nothing_is_flown(
    procs: Processes, router: str, zsession: zenoh.Session, stack: FakeStack, tmp_path: Path
):
    status = Collector(zsession, keys.rrn_status("1"), RrnStatus)
    routes = start_rrn(procs, router, zsession, tmp_path)
    record_route(zsession, stack, status)
    path = next((routes / "1").glob("*.csv"))
    lines = path.read_text().splitlines()
    lines[3] = lines[3].replace("forward 50", "forward 5000")
    path.write_text("\n".join(lines) + "\n")
    stack.move_to(pose(0, 0, 0, state=FlightState.STANDBY))
    zsession.put(keys.rrn_control("1"), f"repeat {path.stem} open")
    refused = status.wait_for(
        lambda s: s.state == "refused" and "repeat" in (s.reason or ""), 5, "repeat refused"
    )
    assert f"{path.name}:4:" in (refused.reason or "") and "forward 5000" in (refused.reason or "")
    assert stack.sent_by_rrn() == []


def test_one_process_serves_many_ids(procs: Processes, router: str, zsession: zenoh.Session, tmp_path: Path):
    start_rrn(procs, router, zsession, tmp_path, "1", "alpha")
    statuses = get_one(zsession, "tello/*/rrn/status", RrnStatus)
    assert sorted(s.id for s in statuses) == ["1", "alpha"] and all(s.state == "idle" for s in statuses)
    zsession.put(keys.rrn_control("alpha"), "record")  # no twin for alpha: refused, and drone 1 is untouched
    wait_until(lambda: status_now(zsession, "alpha").state == "refused", 5, what="alpha refused")
    assert status_now(zsession, "1").state == "idle"
