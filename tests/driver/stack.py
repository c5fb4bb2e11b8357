"""The driver tests' first end-to-end stack, still used by four tests written against it while
tests/support's Stack was being made (station mode, the guard, the recorder, the viewer); new tests use
tests.support.Stack."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from common import keys
from common.models import DriverStatus, Event, SimFaults, SimTruth
from tests.support import BLOCK, Collector, Proc, Processes, get_one, private_loopback_base, wait_until


@dataclass
class Stack:
    """Handles on one running driver (and usually a sim) for drones `ids`."""

    procs: Processes
    router: str
    session: zenoh.Session
    ids: list[str]
    sim_base: str
    local_base: str
    driver: Proc | None = None
    drone_ips: list[str] | None = None  # station mode: one address per drone instead of the sim_base scheme
    events: dict[str, Collector[Event]] = field(default_factory=dict)
    truth: dict[str, Collector[SimTruth]] = field(default_factory=dict)

    def start_sim(self, *flags: str) -> Proc:
        where = ["--drone-ip", *self.drone_ips] if self.drone_ips else ["--ip", self.sim_base]
        proc = self.procs.service(
            "services.sim", "--id", *self.ids, *where, "--zenoh", self.router, "--no-noise", *flags
        )
        for i in self.ids:
            self.truth[i] = Collector(self.session, keys.sim_truth(i), SimTruth)
            wait_until(lambda i=i: self.truth[i].last(), 15.0, what=f"sim truth of drone {i}")
        return proc

    def start_driver(
        self, *flags: str, config: dict[str, object] | None = None, tmp: Path | None = None
    ) -> Proc:
        self.driver = self.new_driver(self.ids, *flags, config=config, tmp=tmp)
        return self.driver

    def new_driver(
        self, ids: list[str], *flags: str, config: dict[str, object] | None = None, tmp: Path | None = None
    ) -> Proc:
        """A driver for `ids`, started and waited for until its link to every drone is up."""
        args = [
            "--id",
            *ids,
            "--drone-ip",
            *(self.drone_ips or [self.sim_base]),
            "--local-ip",
            self.local_base,
            "--zenoh",
            self.router,
            "--log-level",
            "DEBUG",
            *flags,
        ]
        if config:
            assert tmp is not None
            path = tmp / "driver.json"
            path.write_text(json.dumps({"driver": config}))
            args += ["--config", str(path)]
        for i in ids:
            self.events.setdefault(i, Collector(self.session, keys.events(i), Event))
        proc = self.procs.service("services.driver", *args)
        for i in ids:
            wait_until(
                lambda i=i: (s := self.status(i)) is not None and s.link == "up",
                15.0,
                what=f"driver link up for drone {i}",
            )
        return proc

    def put(self, text: str, drone: str = "1") -> None:
        self.session.put(keys.cmd(drone), text.encode(), congestion_control=BLOCK)

    def fault(self, faults: SimFaults, drone: str = "1") -> None:
        self.session.put(
            keys.sim_faults(drone),
            faults.model_dump_json(exclude_none=True).encode(),
            congestion_control=BLOCK,
        )

    def status(self, drone: str = "1") -> DriverStatus | None:
        got = get_one(self.session, keys.driver_status(drone), DriverStatus, timeout=2.0)
        return got[0] if got else None

    def wait_event(self, drone: str, timeout: float, what: str, **match: object) -> Event:
        def ok(e: Event) -> bool:
            return all(getattr(e, k) == v for k, v in match.items())

        return self.events[drone].wait_for(ok, timeout, what=what)

    def has_event(self, drone: str, **match: object) -> bool:
        return any(all(getattr(e, k) == v for k, v in match.items()) for e in self.events[drone].snapshot())

    def flying(self, drone: str = "1") -> bool:
        last = self.truth[drone].last()
        return bool(last and last.flying)

    def take_off(self, drone: str = "1") -> None:
        self.put("takeoff", drone)
        wait_until(
            lambda: (t := self.truth[drone].last()) and t.flying and t.z > 0.7,
            10.0,
            what=f"drone {drone} in the air",
        )
        wait_until(
            lambda: self.has_event(drone, type="answered", cmd="takeoff"), 5.0, what="takeoff answered"
        )

    def wait_landed(self, drone: str = "1", timeout: float = 10.0) -> None:
        wait_until(
            lambda: (t := self.truth[drone].last()) and not t.flying, timeout, what=f"drone {drone} landed"
        )


def new_stack(procs: Processes, router: str, session: zenoh.Session, ids: list[str] | None = None) -> Stack:
    return Stack(procs, router, session, ids or ["1"], private_loopback_base(), private_loopback_base())
