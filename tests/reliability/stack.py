"""A private stack for the reliability tests: sim, driver, twin, rrn on private loopback addresses.

Every process is started through the `procs` fixture (stopped by pid at
teardown); every address comes from private_loopback_base(), so these tests
never share a UDP address with each other or with a running run_all.sh.
Timers are shortened through one TOML file that every service reads its own
section of.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from common import keys
from common.models import DriverStatus, Event, Pose, RrnStatus, SimFaults, SimTruth, StateFrame
from common.session import put_msg
from tests.support import BLOCK, Collector, Proc, Processes, get_one, private_loopback_base, wait_until

CLK_TCK = os.sysconf("SC_CLK_TCK")
SERVICES = ("sim", "driver", "twin", "rrn")


def toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def write_config(path: Path, sections: dict[str, dict[str, object]]) -> Path:
    lines: list[str] = []
    for name, values in sections.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in values.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, from /proc/<pid>/stat."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for pid {pid}")


@dataclass
class Stack:
    """Router endpoint, config and the service processes of one drone (id 1)."""

    procs: Processes
    endpoint: str
    tmp: Path
    sections: dict[str, dict[str, object]] = field(default_factory=dict)
    drone_id: str = "1"
    sim_base: str = field(default_factory=private_loopback_base)
    local_base: str = field(default_factory=private_loopback_base)
    running: dict[str, Proc] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.config = write_config(self.tmp / "stack.toml", self.sections)
        self.record_dir = self.tmp / "recordings"
        self.routes_dir = self.tmp / "routes"

    def sim(self, *extra: str) -> Proc:
        return self._start("sim", "--ip", self.sim_base, "--no-noise", *extra)

    def driver(self, *extra: str) -> Proc:
        return self._start("driver", "--drone-ip", self.sim_base, "--local-ip", self.local_base, *extra)

    def twin(self) -> Proc:
        return self._start("twin", "--record-dir", str(self.record_dir))

    def rrn(self) -> Proc:
        return self._start("rrn", "--routes-dir", str(self.routes_dir))

    def controller(self, name: str = "pilot", rc: str | None = None) -> Proc:
        args = ["--zenoh", self.endpoint, "--id", self.drone_id, "--name", name]
        proc = self.procs.service("tests.reliability.controller", *args, *(["--rc", rc] if rc else []))
        self.running[f"controller-{name}"] = proc
        return proc

    def _start(self, name: str, *args: str) -> Proc:
        proc = self.procs.service(
            f"services.{name}",
            "--id",
            self.drone_id,
            "--zenoh",
            self.endpoint,
            "--config",
            str(self.config),
            *args,
        )
        self.running[name] = proc
        return proc

    def exited(self) -> list[str]:
        return [f"{name} (rc {p.popen.poll()})" for name, p in self.running.items() if not p.alive()]


class Watch:
    """The test's own Zenoh view of drone 1: truth, events, state, and queries."""

    def __init__(self, session: zenoh.Session, drone_id: str = "1"):
        self.session = session
        self.id = drone_id
        self.truth = Collector(session, keys.sim_truth(drone_id), SimTruth)
        self.events = Collector(session, keys.events(drone_id), Event)
        self.state = Collector(session, keys.state(drone_id), StateFrame)

    def put(self, text: str) -> None:
        self.session.put(keys.cmd(self.id), text.encode(), congestion_control=BLOCK)

    def fault(self, **faults: object) -> None:
        put_msg(self.session, keys.sim_faults(self.id), SimFaults(**faults))  # type: ignore[arg-type]

    def status(self, timeout: float = 1.0) -> DriverStatus | None:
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
        replies = self.session.liveliness().get(keys.alive_all(self.id), timeout=1.0)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    def last_truth(self) -> SimTruth:
        last = self.truth.last()
        assert last is not None, "no sim truth yet"
        return last

    def answered(self, cmd: str, after: float, timeout: float) -> Event:
        return self.events.wait_for(
            lambda e: e.type == "answered" and e.cmd == cmd and e.t >= after, timeout, f"`{cmd}` answered"
        )

    def take_off(self, timeout: float = 20.0) -> None:
        wait_until(self.link_up, 30.0, interval=0.2, what="driver link up")
        t0 = time.time()
        self.put("takeoff")
        self.answered("takeoff", t0, timeout)
        wait_until(lambda: self.last_truth().flying and self.last_truth().z > 0.6, 5.0, what="airborne")

    def events_of(self, kind: str, after: float = 0.0) -> list[Event]:
        return [e for e in self.events.snapshot() if e.type == kind and e.t >= after]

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
