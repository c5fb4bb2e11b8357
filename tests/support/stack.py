"""The one Stack: tello-twin's services as child processes, wired exactly as deploy/run_all.sh wires them.

Each service's command line comes from deploy/wiring.py (the supervisor's
table), on private loopback addresses (private_loopback_base) and a router
the test started; timers are shortened through one TOML file that every
service reads its own section of. Every process goes through the test's
`procs`, so it is stopped by pid at teardown even on failure.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from common.models import DriverStatus, Event, SimFaults, SimTruth
from deploy.wiring import Layout, service_argv
from tests.support.net import free_tcp_port, private_loopback_base
from tests.support.probe import Probe
from tests.support.processes import Proc, Processes
from tests.support.wait import wait_until
from tests.support.zenoh_io import Collector

# The sim without sensor noise, so that tests can compare heights and positions exactly.
TEST_SECTIONS: dict[str, dict[str, object]] = {"sim": {"noise": False}}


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


def start_wired(
    procs: Processes, name: str, layout: Layout, zenoh: str, *extra: str, env: dict[str, str] | None = None
) -> Proc:
    """One service of the stack, started with the command line run_all.sh gives it, plus `extra` flags
    (later flags win) and `env` over the environment; for a test whose services each open their own
    Zenoh client config."""
    return procs.start(name, *service_argv(name, layout, zenoh)[1:], *extra, env=env)


@dataclass
class Stack:
    """Router endpoint, stack config and the service processes for drones `ids`, with a probe per drone."""

    procs: Processes
    endpoint: str
    tmp: Path
    sections: dict[str, dict[str, object]] = field(default_factory=dict)
    ids: list[str] = field(default_factory=lambda: ["1"])
    session: zenoh.Session | None = None  # the test's own session, for the probes
    sim_base: str = field(default_factory=private_loopback_base)
    local_base: str = field(default_factory=private_loopback_base)
    drone_ips: Sequence[str] = ()  # station mode: one address per drone instead of the sim_base scheme
    viz_port: int = field(default_factory=free_tcp_port)  # never the Foxglove default a user's viewer has
    running: dict[str, Proc] = field(default_factory=dict)
    driver: Proc | None = None  # the driver started last
    probes: dict[str, Probe] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.tmp.mkdir(parents=True, exist_ok=True)
        sections = {
            name: {**TEST_SECTIONS.get(name, {}), **self.sections.get(name, {})}
            for name in (*TEST_SECTIONS, *self.sections)
        }
        self.config = write_config(self.tmp / "stack.toml", sections)
        self.record_dir = self.tmp / "recordings"
        self.routes_dir = self.tmp / "routes"

    @classmethod
    def start(
        cls,
        procs: Processes,
        endpoint: str,
        services: Sequence[str] = (),
        ids: Sequence[str] = ("1",),
        config: dict[str, dict[str, object]] | None = None,
        session: zenoh.Session | None = None,
        tmp: Path | None = None,
        drone_ips: Sequence[str] = (),
    ) -> Stack:
        """A stack on `endpoint` for drones `ids` with `config`'s sections; `services` started in order.

        `drone_ips` puts it in station mode: sim and driver meet at one address per drone."""
        where = tmp or procs.log_dir / f"stack-{len(procs.procs)}"
        stack = cls(procs, endpoint, where, config or {}, list(ids), session, drone_ips=drone_ips)
        for name in services:
            stack.service(name)
        return stack

    @property
    def drone_id(self) -> str:
        return self.ids[0]

    def layout(self, ids: Sequence[str]) -> Layout:
        return Layout(
            ids=list(ids),
            sim_ip=self.sim_base,
            local_ip=self.local_base,
            drone_ips=self.drone_ips,
            viz_port=self.viz_port,
            record_dir=self.record_dir,
            routes_dir=self.routes_dir,
            trajectory_dir=self.record_dir,
            log_dir=self.tmp,
            config=str(self.config),
        )

    def service(
        self, name: str, *extra: str, ids: Sequence[str] | None = None, env: dict[str, str] | None = None
    ) -> Proc:
        """Start one service as run_all.sh does, plus `extra` flags (later flags win) and `env`."""
        layout = self.layout(ids or self.ids)
        proc = start_wired(self.procs, name, layout, self.endpoint, *extra, env=env)
        self.running[name] = proc
        return proc

    def controller(self, name: str = "pilot", rc: str | None = None) -> Proc:
        """A stand-in pilot holding a controller token (tests/reliability/controller.py)."""
        args = ["--zenoh", self.endpoint, "--id", self.drone_id, "--name", name]
        proc = self.procs.service("tests.reliability.controller", *args, *(["--rc", rc] if rc else []))
        self.running[f"controller-{name}"] = proc
        return proc

    def exited(self) -> list[str]:
        return [f"{name} (rc {p.popen.poll()})" for name, p in self.running.items() if not p.alive()]

    # ---- with the test's session: probes, and waits on them ----------------------

    def probe(self, drone: str = "1") -> Probe:
        if drone not in self.probes:
            assert self.session is not None, "a Stack without a session has no probes"
            self.probes[drone] = Probe(self.session, drone)
        return self.probes[drone]

    def start_sim(self, *extra: str) -> Proc:
        """The sim (plus `extra` flags), waited for until it publishes the truth of every drone."""
        for i in self.ids:
            self.probe(i)
        proc = self.service("sim", *extra)
        for i in self.ids:
            wait_until(self.probe(i).truth.last, 15.0, what=f"sim truth of drone {i}")
        return proc

    def start_driver(self, *flags: str, config: dict[str, object] | None = None) -> Proc:
        self.driver = self.new_driver(self.ids, *flags, config=config)
        return self.driver

    def new_driver(self, ids: list[str], *flags: str, config: dict[str, object] | None = None) -> Proc:
        """A driver for `ids` (DEBUG log), started and waited for until its link to every drone is up."""
        args = ["--log-level", "DEBUG", *flags]
        if config:
            path = self.tmp / f"driver-{len(self.procs.procs)}.json"
            path.write_text(json.dumps({"driver": config}))
            args += ["--config", str(path)]
        for i in ids:
            self.probe(i)
        proc = self.service("driver", *args, ids=ids)
        for i in ids:
            wait_until(self.probe(i).link_up, 15.0, what=f"driver link up for drone {i}")
        return proc

    @property
    def events(self) -> dict[str, Collector[Event]]:
        return {i: p.events for i, p in self.probes.items()}

    @property
    def truth(self) -> dict[str, Collector[SimTruth]]:
        return {i: p.truth for i, p in self.probes.items()}

    def put(self, text: str, drone: str = "1") -> None:
        self.probe(drone).put(text)

    def fault(self, faults: SimFaults, drone: str = "1") -> None:
        self.probe(drone).fault(faults)

    def fault_applied(
        self, faults: SimFaults, drone: str = "1", timeout: float = 10.0, probe: Probe | None = None
    ) -> None:
        """Put `faults` (through `probe`, the stack's own by default) and wait until the sim's log says
        it applied them. A fault has no answer, and it and a command travel to two processes (the sim;
        the driver, then the sim), which nothing orders: a test whose command must meet the fault
        waits for this first."""
        sim = self.running["sim"]
        line = f"drone {drone}: faults now"
        before = sim.log().count(line)
        (probe or self.probe(drone)).fault(faults)
        wait_until(
            lambda: sim.log().count(line) > before,
            timeout,
            interval=0.05,
            what=f"the sim applying drone {drone}'s faults",
        )

    def status(self, drone: str = "1") -> DriverStatus | None:
        return self.probe(drone).status()

    def wait_event(self, drone: str, timeout: float, what: str, **match: object) -> Event:
        return self.probe(drone).wait_event(timeout, what, **match)

    def has_event(self, drone: str, **match: object) -> bool:
        return self.probe(drone).has_event(**match)

    def flying(self, drone: str = "1") -> bool:
        return self.probe(drone).flying()

    def take_off(self, drone: str = "1") -> None:
        self.probe(drone).take_off()

    def wait_landed(self, drone: str = "1", timeout: float = 10.0) -> None:
        self.probe(drone).wait_landed(timeout)

    def wait_video_stopped(self, drone: str = "1", quiet_s: float = 0.5, timeout: float = 10.0) -> None:
        """Wait until the driver has had no video of `drone` for `quiet_s`: after a streamoff's answer,
        it has then put the last frame that was on its way."""

        def quiet() -> bool:
            status = self.status(drone)
            age = status.video.age if status is not None and status.video is not None else None
            return age is not None and age > quiet_s

        wait_until(quiet, timeout, what=f"the driver's video of drone {drone} stopped")

    def close(self) -> None:
        for probe in self.probes.values():
            probe.close()
