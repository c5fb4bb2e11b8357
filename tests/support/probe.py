"""The one probe of a drone: the test's own Zenoh view of its truth, events, state, status and pose."""

from __future__ import annotations

import time

import zenoh

from common import keys
from common.liveliness import alive_keys
from common.models import DriverStatus, Event, Pose, RrnStatus, SimFaults, SimTruth, StateFrame
from common.session import put_msg
from tests.support.wait import wait_until
from tests.support.zenoh_io import BLOCK, Collector, get_one


def truth_now(
    truth: Collector[SimTruth], timeout: float = 5.0, what: str = "the sim's truth now"
) -> SimTruth:
    """The drone's truth as it is now: the first the sim takes from this moment on. The last one
    received may be older (truth comes over Zenoh at the sim's state rate), from before an answer."""
    now = time.time()
    return truth.wait_for(lambda t: t.t >= now, timeout, what=what)


class Probe:
    """Collects one drone's sim truth, driver events and state frames; puts its commands and sim faults."""

    def __init__(self, session: zenoh.Session, drone_id: str = "1"):
        self.session = session
        self.id = drone_id
        self.truth = Collector(session, keys.sim_truth(drone_id), SimTruth)
        self.events = Collector(session, keys.events(drone_id), Event)
        self.state = Collector(session, keys.state(drone_id), StateFrame)

    def put(self, text: str) -> None:
        self.session.put(keys.cmd(self.id), text.encode(), congestion_control=BLOCK)

    def fault(self, faults: SimFaults) -> None:
        put_msg(self.session, keys.sim_faults(self.id), faults)

    def status(self, timeout: float = 2.0) -> DriverStatus | None:
        replies = get_one(self.session, keys.driver_status(self.id), DriverStatus, timeout=timeout)
        return replies[0] if replies else None

    def pose(self, timeout: float = 1.0) -> Pose | None:
        replies = get_one(self.session, keys.twin_pose(self.id), Pose, timeout=timeout)
        return replies[0] if replies else None

    def rrn_status(self, timeout: float = 1.0) -> RrnStatus | None:
        replies = get_one(self.session, keys.rrn_status(self.id), RrnStatus, timeout=timeout)
        return replies[0] if replies else None

    def fresh_pose(self) -> Pose | None:
        pose = self.pose()
        return pose if pose is not None and not pose.stale else None

    def link_up(self) -> bool:
        status = self.status()
        return status is not None and status.link == "up"

    def tokens(self) -> set[str]:
        """Every liveliness token of this drone: its services' and its controllers'."""
        found: set[str] = set()
        for selector in (keys.alive(self.id, keys.ANY), keys.alive_control_all(self.id)):
            found |= alive_keys(self.session, selector, timeout=1.0)
        return found

    def truth_now(self, timeout: float = 5.0) -> SimTruth:
        return truth_now(self.truth, timeout, what=f"drone {self.id}'s truth now")

    def last_truth(self) -> SimTruth:
        last = self.truth.last()
        assert last is not None, "no sim truth yet"
        return last

    def flying(self) -> bool:
        last = self.truth.last()
        return bool(last and last.flying)

    def wait_event(self, timeout: float, what: str, **match: object) -> Event:
        def ok(e: Event) -> bool:
            return all(getattr(e, k) == v for k, v in match.items())

        return self.events.wait_for(ok, timeout, what=what)

    def has_event(self, **match: object) -> bool:
        return any(all(getattr(e, k) == v for k, v in match.items()) for e in self.events.snapshot())

    def events_of(self, kind: str, after: float = 0.0) -> list[Event]:
        return [e for e in self.events.snapshot() if e.type == kind and e.t >= after]

    def answered(self, cmd: str, after: float, timeout: float) -> Event:
        return self.events.wait_for(
            lambda e: e.type == "answered" and e.cmd == cmd and e.t >= after, timeout, f"`{cmd}` answered"
        )

    def take_off(self, timeout: float = 20.0) -> None:
        """Once the driver's link is up: `takeoff`, answered, and the sim's drone in the air."""
        wait_until(self.link_up, 30.0, interval=0.2, what=f"driver link up for drone {self.id}")
        t0 = time.time()
        self.put("takeoff")
        self.answered("takeoff", t0, timeout)
        wait_until(
            lambda: self.last_truth().flying and self.last_truth().z > 0.6,
            5.0,
            what=f"drone {self.id} in the air",
        )

    def wait_landed(self, timeout: float = 10.0) -> None:
        wait_until(lambda: (t := self.truth.last()) and not t.flying, timeout, what=f"drone {self.id} landed")

    def hover_after(self, t: float, timeout: float, speed: float = 0.05) -> SimTruth:
        """The first truth sample after `t` with the drone flying and (nearly) still."""
        return self.truth.wait_for(
            lambda s: s.t > t and s.flying and abs(s.vx) < speed and abs(s.vy) < speed and abs(s.vz) < speed,
            timeout,
            "hover",
        )

    def landed_after(self, t: float, timeout: float) -> SimTruth:
        return self.truth.wait_for(lambda s: s.t > t and not s.flying, timeout, "landed")

    def close(self) -> None:
        for c in (self.truth, self.events, self.state):
            c.close()
