"""Chaos soak: a fleet flies random valid commands while a seeded schedule combines faults.

    python -m bench.chaos_soak --seconds 120 --drones 3 --seed 1
    python -m bench.chaos_soak --seconds 1800 --seed 7 --name chaos_soak_30min

The stack is ./deploy/run_all.sh --headless (the supervisor owns router, sim,
driver, twin and rrn; free port, private loopback addresses, no viewer or
recorder) with shortened driver timers; each drone has a test controller
(tests/reliability/controller.py, restarted by the soak after a kill). The
flyer puts moves, rotations, rc and record-then-repeat routes (rrn, open
loop) for every drone whose controller is up, and takes a landed drone off
again. The schedule (bench/chaos_schedule.py, logged to <name>.log as JSON
lines, reproduced by the seed) SIGKILLs and SIGSTOPs controllers, driver,
twin, rrn and router, injects sim faults (dropped replies, lost state, cut
link, battery drops) and floods bad commands. The invariants
(bench/chaos_invariants.py) are checked over the sim's truth afterwards;
recovery is timed live from each fault's end: a supervised service until
its presence tokens are back (and, for the driver, every link up), a
controller until its token is back, a sim fault or flood until the drone's
link is up with fresh state and an empty queue. A service not back within
RECOVER_LIMIT_S, or one the supervisor gives up on, is a `restart`
violation. Figures: faults by kind, violations with details, recovery p50/p99
per kind; printed and written to bench/results/<name>.json.

The seed fixes the schedule and the flyer's dice; what the drones do in
between depends on timing, so two runs with one seed fly alike, not the same.
"""

from __future__ import annotations

import argparse
import heapq
import json
import logging
import random
import signal
import sys
import tempfile
import threading
import time
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TextIO

import zenoh

from bench.chaos_invariants import (
    Bounds,
    DroneRecord,
    Interval,
    Issue,
    Observed,
    Recording,
    Sample,
    Violation,
    check,
    check_recordings,
    subtract,
)
from bench.chaos_schedule import Fault, make_schedule
from bench.measurement import percentiles
from bench.reporting import RESULTS, machine, print_table
from common import codec, keys
from common.linefile import LineFileError, complete_lines
from common.liveliness import alive_keys
from common.models import DriverStatus, Pose, RrnStatus, SimFaults, SimTruth
from common.session import CONTROLLER_LEASE_MS, decoded, make_config
from services.twin.recording import RecordingFileError, load_trajectory
from tests.support import (
    BLOCK,
    ROOT,
    Proc,
    Processes,
    wait_for_port,
    wait_until,
)
from tests.support.run_all import RunAll, send
from tests.support.stack import write_config

log = logging.getLogger("chaos_soak")

GRACE_S = 3.0
IDLE_LIMIT_S = 20.0
WATCHDOG_S = 15.0  # the sim's own (default)
PACING_S = 0.1
ZENOH_LEASE_S = 10.0  # zenoh's default link lease: how long a frozen router goes unnoticed
ROUTER_CHECK_S = 0.5
RECOVER_S = 25.0  # after a driver outage or link fault: tries x timeout, then a fail-safe landing
RECOVER_LIMIT_S = 45.0  # a fault not recovered this long after its end is a violation
MAX_RESTARTS = 20  # run_all.sh --max-restarts: the schedule kills a service at most ~5 times a minute
SERVICES = ("sim", "driver", "twin", "rrn")
SIM_FAULT_VALUES = {
    "drop_replies": SimFaults(drop_replies=0.5),
    "lost_state": SimFaults(state_stream=False),
    "link_cut": SimFaults(link_cut=True),
    "battery_low": SimFaults(battery=8.0),  # below battery_warn, above battery_critical: no landing
    "battery_critical": SimFaults(battery=3.0),  # below battery_critical: the driver lands
}
HEALTHY = SimFaults(drop_replies=0.0, state_stream=True, link_cut=False)
LANDING_SIM_FAULTS = ("drop_replies", "lost_state", "link_cut", "battery_critical")
BAD_COMMANDS = (
    "forward 5000",
    "cw 0",
    "jump 3",
    "wifi ssid pass",
    "rc 0 0 0 500",
    "speed 5",
    "go 1 1 1 1",
    "takeoff now",
    "land 1",
    "x" * 300,
    '{"cmd": "land", "args": [1]}',
    '{"cmd": "forward", "args": ["far"]}',
)


@dataclass(frozen=True)
class Options:
    seconds: float
    drones: int
    seed: int
    mean_gap_s: float
    name: str
    out: Path  # the results file; the schedule's log goes beside it as <out>.log


def parse_args(argv: list[str] | None = None) -> Options:
    p = argparse.ArgumentParser(prog="chaos_soak", description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=120.0, help="length of the fault schedule (default 120)")
    p.add_argument("--drones", type=int, default=3)
    p.add_argument("--seed", type=int, default=1, help="seed of the schedule and the flyer (default 1)")
    p.add_argument("--mean-gap", type=float, default=3.0, help="mean s between two faults (default 3)")
    p.add_argument("--name", default="chaos_soak", help="results file bench/results/<name>.json and .log")
    p.add_argument("--out", type=Path, help="write the results here instead (the log beside it, .log)")
    a = p.parse_args(argv)
    return Options(a.seconds, a.drones, a.seed, a.mean_gap, a.name, a.out or RESULTS / f"{a.name}.json")


# ---- the supervised stack ---------------------------------------------------


def start_run_all(tmp: Path, drones: int, config: Path) -> RunAll:
    """./deploy/run_all.sh --headless without viewer and recorder, on a free port."""
    flags = ["--headless", "--no-viz", "--no-record", "--drones", str(drones), "--config", str(config)]
    return RunAll(tmp, *flags, "--max-restarts", str(MAX_RESTARTS))


# ---- what the soak sees -----------------------------------------------------


class Recorder:
    """Truth samples and received commands per drone, and each drone's rrn repeats, from Zenoh."""

    def __init__(self, session: zenoh.Session, ids: list[str]):
        self.ids = ids
        self.lock = threading.Lock()
        self.drones = {i: DroneRecord() for i in ids}
        self.last: dict[str, SimTruth] = {}
        self.repeating: dict[str, float | None] = {i: None for i in ids}  # start of the running repeat
        self.repeats: dict[str, list[Interval]] = {i: [] for i in ids}
        self.poses: dict[str, list[float]] = {i: [] for i in ids}
        self.subs = [
            session.declare_subscriber(keys.twin_pose(keys.ANY), decoded(Pose, self._on_pose)),
            session.declare_subscriber(keys.sim_truth(keys.ANY), decoded(SimTruth, self._on_truth)),
            session.declare_subscriber(keys.rrn_status(keys.ANY), decoded(RrnStatus, self._on_rrn)),
        ]

    def _on_truth(self, truth: SimTruth) -> None:
        if truth.id not in self.drones:
            return
        with self.lock:
            rec = self.drones[truth.id]
            rec.samples.append(Sample(truth.t, truth.flying, truth.z))
            rec.received.extend(truth.received)
            self.last[truth.id] = truth

    def _on_pose(self, pose: Pose) -> None:
        if pose.id in self.poses and not pose.stale:
            with self.lock:
                self.poses[pose.id].append(pose.t)

    def _on_rrn(self, status: RrnStatus) -> None:
        if status.id not in self.drones:
            return
        with self.lock:
            started = self.repeating[status.id]
            if status.state == "repeating" and started is None:
                self.repeating[status.id] = status.t
            elif status.state != "repeating" and started is not None:
                self.repeats[status.id].append(Interval(started, status.t, "rrn repeat"))
                self.repeating[status.id] = None

    def truth(self, drone: str) -> SimTruth | None:
        with self.lock:
            return self.last.get(drone)

    def repeat_running(self, drone: str) -> bool:
        with self.lock:
            return self.repeating[drone] is not None

    def close(self, now: float) -> None:
        for sub in self.subs:
            sub.undeclare()
        with self.lock:
            for drone, started in self.repeating.items():
                if started is not None:
                    self.repeats[drone].append(Interval(started, now, "rrn repeat"))


# ---- the flyer --------------------------------------------------------------


@dataclass
class Pilot:
    """One drone's random flying: what is due next, and the route being recorded."""

    drone: str
    rng: random.Random
    next_at: float = 0.0
    rc_stop_at: float | None = None
    script: list[tuple[float, str, str]] = field(default_factory=list)  # (at, key kind, payload)
    paused_until: float = 0.0
    routes: int = 0
    last_takeoff: float = 0.0


class Flyer:
    """Random valid commands for every drone whose controller is up; issues of once-only commands kept."""

    def __init__(
        self, session: zenoh.Session, recorder: Recorder, seed: int, controller_down: dict[str, bool]
    ):
        self.session = session
        self.recorder = recorder
        self.controller_down = controller_down  # shared with Chaos, which kills and restarts them
        self.pilots = {d: Pilot(d, random.Random(f"{seed}/flyer/{d}")) for d in recorder.ids}
        self.issued: dict[str, list[Issue]] = defaultdict(list)
        self.landing_faults: dict[str, int] = defaultdict(int)  # active faults that may land a drone
        self.flooding: set[str] = set()
        self.counts: dict[str, int] = defaultdict(int)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="flyer", daemon=True)

    def put(self, drone: str, text: str) -> None:
        self.session.put(keys.cmd(drone), text.encode(), congestion_control=BLOCK)

    def issue(self, drone: str, text: str) -> None:
        self.issued[drone].append(Issue(time.time(), text))
        self.put(drone, text)

    def _run(self) -> None:
        while not self.stop.wait(0.1):
            for pilot in self.pilots.values():
                try:
                    self._step(pilot, time.time())
                except zenoh.ZError as exc:  # the router is down: the next step tries again
                    log.debug("drone %s: put failed: %s", pilot.drone, exc)

    def _step(self, p: Pilot, now: float) -> None:
        d = p.drone
        if self.controller_down[d] or d in self.flooding:
            return  # the pilot's app is dead (or the flood owns the key): no commands
        if p.script:
            at, kind, payload = p.script[0]
            if now >= at:
                p.script.pop(0)
                self._scripted(p, kind, payload, now)
            return
        if now < p.paused_until and self.recorder.repeat_running(d):
            return
        if p.rc_stop_at is not None and now >= p.rc_stop_at:
            self.put(d, "rc 0 0 0 0")
            p.rc_stop_at = None
        truth = self.recorder.truth(d)
        if truth is None or now < p.next_at:
            return
        if not truth.flying:
            if self.landing_faults[d] == 0 and now - p.last_takeoff > 8.0 and truth.battery > 20.0:
                self.issue(d, "takeoff")
                self.counts["takeoff"] += 1
                p.last_takeoff = now
                p.next_at = now + 6.0
            return
        roll = p.rng.random()
        if roll < 0.5:
            self.issue(d, self._move(p, truth.z))
            self.counts["move"] += 1
            p.next_at = now + 1.5
        elif roll < 0.7:
            self.issue(d, f"{p.rng.choice(('cw', 'ccw'))} {p.rng.randint(15, 120)}")
            self.counts["rotation"] += 1
            p.next_at = now + 1.8
        elif roll < 0.92:
            a, b, c, y = (p.rng.randint(-40, 40) for _ in range(4))
            self.put(d, f"rc {a} {b} {c} {y}")
            self.counts["rc"] += 1
            p.rc_stop_at = now + 1.0
            p.next_at = now + 1.5
        else:
            self._plan_route(p, now)

    def _move(self, p: Pilot, z: float) -> str:
        words = ["forward", "back", "left", "right"]
        if z < 1.6:
            words.append("up")
        if z > 0.9:
            words.append("down")
        word = p.rng.choice(words)
        return f"{word} {p.rng.randint(20, 40 if word in ('up', 'down') else 60)}"

    def _plan_route(self, p: Pilot, now: float) -> None:
        """Record there-and-back (so the repeat starts where the route did), then repeat it open loop."""
        p.routes += 1
        name = f"chaos-{p.drone}-{p.routes}"
        n, a = p.rng.randint(20, 50), p.rng.randint(20, 90)
        steps = [f"forward {n}", f"back {n}", f"cw {a}", f"ccw {a}"]
        p.script = [(now, "rrn", f"record {name}")]
        t = now + 0.5
        for step in steps:
            p.script.append((t, "cmd", step))
            t += 2.5
        p.script.append((t + 0.5, "rrn", "stop"))
        p.script.append((t + 1.5, "repeat", f"repeat {name} open|{'|'.join(steps)}"))
        self.counts["route"] += 1

    def _scripted(self, p: Pilot, kind: str, payload: str, now: float) -> None:
        if kind == "cmd":
            self.issue(p.drone, payload)
            return
        if kind == "repeat":
            control, *steps = payload.split("|")
            for step in steps:  # every step may be sent once more by the repeat
                self.issued[p.drone].append(Issue(now, step))
            payload = control
            p.paused_until = now + 40.0
            p.next_at = now + 1.0
            self.counts["repeat"] += 1
        self.session.put(keys.rrn_control(p.drone), payload.encode(), congestion_control=BLOCK)


# ---- faults -----------------------------------------------------------------


@dataclass
class Applied:
    """A fault as it was applied: its own times (wall clock), and how long recovery took."""

    fault: Fault
    start: float
    end: float | None = None  # SIGCONT, restart, clear, end of flood; the kill itself for a supervised kill
    recovered: float | None = None
    killed_pid: int | None = None

    @property
    def recovery_s(self) -> float | None:
        if self.end is None or self.recovered is None:
            return None
        return max(0.0, self.recovered - self.end)


class Chaos:
    """Runs the schedule: applies each fault and its end, re-asserts the sim faults, times recovery."""

    def __init__(
        self, run: RunAll, procs: Processes, session: zenoh.Session, flyer: Flyer, log_file: TextIO
    ) -> None:
        ids = flyer.recorder.ids
        self.run = run
        self.procs = procs
        self.session = session
        self.ids = ids
        self.flyer = flyer
        self.log_file = log_file
        self.controllers = {d: self._start_controller(d) for d in ids}
        self.controller_down = flyer.controller_down
        self.sim_faults: dict[str, dict[str, SimFaults]] = {d: {} for d in ids}
        self.applied: list[Applied] = []
        self.pending: list[Applied] = []  # not yet recovered
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [
            threading.Thread(target=self._reassert, name="sim-faults", daemon=True),
            threading.Thread(target=self._watch_recovery, name="recovery", daemon=True),
        ]

    def _start_controller(self, drone: str) -> Proc:
        return self.procs.service(
            "tests.reliability.controller",
            "--zenoh",
            self.run.endpoint,
            "--id",
            drone,
            "--name",
            f"pilot-{drone}",
        )

    def say(self, event: str, **fields: object) -> None:
        self.log_file.write(json.dumps({"t": round(time.time(), 3), "event": event, **fields}) + "\n")
        self.log_file.flush()

    # -- applying ----------------------------------------------------------

    def apply(self, fault: Fault) -> Applied:
        now = time.time()
        a = Applied(fault, now)
        self.say("fault", **{k: v for k, v in fault.as_dict().items() if k != "kind"}, kind=fault.kind)
        if fault.kind in ("kill", "stop") and fault.target.startswith("controller-"):
            drone = fault.target.split("-", 1)[1]
            proc = self.controllers[drone]
            self.controller_down[drone] = True
            proc.signal(signal.SIGKILL if fault.kind == "kill" else signal.SIGSTOP)
        elif fault.kind == "kill":
            a.killed_pid = self.run.pid(fault.target)
            send(a.killed_pid, signal.SIGKILL)
            a.end = now
        elif fault.kind == "stop":
            a.killed_pid = self.run.pid(fault.target)
            send(a.killed_pid, signal.SIGSTOP)
        elif fault.kind == "sim":
            kind = fault.what.split(":", 1)[1]
            with self.lock:
                self.sim_faults[fault.target][kind] = SIM_FAULT_VALUES[kind]
            if kind in LANDING_SIM_FAULTS:
                self.flyer.landing_faults[fault.target] += 1
            self._put_faults(fault.target)
        else:
            self.flyer.flooding.add(fault.target)
            threading.Thread(target=self._flood, args=(fault.target, fault.duration), daemon=True).start()
        with self.lock:
            self.applied.append(a)
        return a

    def finish(self, a: Applied) -> None:
        """The end of a fault that lasts: SIGCONT, a controller restart, a sim fault cleared, a flood over."""
        f = a.fault
        self.say("fault end", what=f.what, target=f.target)
        if f.target.startswith("controller-"):
            drone = f.target.split("-", 1)[1]
            if f.kind == "kill":
                self.controllers[drone].popen.wait(5)
                self.controllers[drone] = self._start_controller(drone)
            else:
                self.controllers[drone].signal(signal.SIGCONT)
            self.controller_down[drone] = False
        elif f.kind == "stop":
            send(a.killed_pid, signal.SIGCONT)
        elif f.kind == "sim":
            kind = f.what.split(":", 1)[1]
            with self.lock:
                self.sim_faults[f.target].pop(kind, None)
                if kind.startswith("battery"):
                    self.sim_faults[f.target]["battery_full"] = SimFaults(battery=100.0)
            if kind in LANDING_SIM_FAULTS:
                self.flyer.landing_faults[f.target] -= 1
            self._put_faults(f.target)
        else:
            self.flyer.flooding.discard(f.target)
        a.end = time.time()
        with self.lock:
            self.pending.append(a)

    def pend(self, a: Applied) -> None:
        with self.lock:
            self.pending.append(a)

    def _put_faults(self, drone: str) -> None:
        with self.lock:
            merged = HEALTHY.model_dump()
            for faults in self.sim_faults[drone].values():
                merged.update(
                    {k: v for k, v in faults.model_dump().items() if v is not None and k != "clear"}
                )
        payload = SimFaults(**merged)
        try:
            self.session.put(keys.sim_faults(drone), codec.to_msgpack(payload), congestion_control=BLOCK)
        except zenoh.ZError as exc:
            log.debug("drone %s: faults not put: %s", drone, exc)

    def _reassert(self) -> None:
        """Every second: a put lost while the router was down must not leave a fault on (or off)."""
        while not self.stop.wait(1.0):
            for drone in self.ids:
                self._put_faults(drone)

    def _flood(self, drone: str, seconds: float) -> None:
        rng = random.Random(f"flood/{drone}/{time.time()}")
        until = time.time() + seconds
        while time.time() < until and not self.stop.is_set():
            try:
                self.session.put(keys.cmd(drone), rng.choice(BAD_COMMANDS).encode())
                self.session.put(keys.cmd(drone), rng.randbytes(rng.randint(1, 64)))
            except zenoh.ZError:
                pass
            time.sleep(0.01)

    # -- recovery -----------------------------------------------------------

    def tokens(self) -> set[str]:
        try:
            return alive_keys(self.session, "tello/*/alive/**", timeout=1.0)
        except zenoh.ZError:
            return set()

    def status(self, drone: str) -> DriverStatus | None:
        try:
            for reply in self.session.get(keys.driver_status(drone), timeout=1.0):
                if reply.ok is not None:
                    return codec.decode(reply.ok.payload.to_bytes(), DriverStatus)
        except (zenoh.ZError, codec.DecodeError):
            return None
        return None

    def recovered(self, a: Applied, tokens: set[str]) -> bool:
        f = a.fault
        if f.target.startswith("controller-"):
            drone = f.target.split("-", 1)[1]
            return keys.alive_control(drone, f"pilot-{drone}") in tokens
        if f.kind in ("kill", "stop"):
            if f.kind == "kill" and self.run.pid(f.target) == a.killed_pid:
                return False  # not restarted yet
            names = SERVICES if f.target == "router" else (f.target,)
            wanted = {keys.alive(d, s) for d in self.ids for s in names}
            if not wanted <= tokens:
                return False
            if f.target not in ("router", "driver"):
                return True
            return all(self._link_fresh(d) for d in self.ids)
        return self._link_fresh(f.target, queue_empty=f.kind == "flood")

    def _link_fresh(self, drone: str, queue_empty: bool = False) -> bool:
        s = self.status(drone)
        return (
            s is not None
            and s.link == "up"
            and s.state_age is not None
            and s.state_age < 1.0
            and (not queue_empty or s.queue == 0)
        )

    def _watch_recovery(self) -> None:
        while not self.stop.wait(0.2):
            with self.lock:
                waiting = list(self.pending)
            if not waiting:
                continue
            tokens = self.tokens()
            now = time.time()
            for a in waiting:
                if self.recovered(a, tokens):
                    a.recovered = time.time()
                    self.say("recovered", what=a.fault.what, target=a.fault.target, after_s=a.recovery_s)
                elif a.end is not None and now - a.end > RECOVER_LIMIT_S:
                    self.say("not recovered", what=a.fault.what, target=a.fault.target)
                else:
                    continue
                with self.lock:
                    self.pending.remove(a)

    def open_faults(self) -> int:
        with self.lock:
            return len(self.pending)


# ---- the run ----------------------------------------------------------------


def stack_config(tmp: Path, seed: int) -> Path:
    return write_config(
        tmp / "stack.toml",
        {
            # A battery that lasts (10 h of motors): only the injected drops may land a drone.
            "sim": {
                "seed": seed,
                "noise": False,
                "flight_minutes": 600.0,
                "camera_width": 160,
                "camera_height": 120,
            },
            "driver": {"grace_s": GRACE_S, "idle_limit_s": IDLE_LIMIT_S, "pacing_s": PACING_S},
            "twin": {"record_dir": str(tmp / "recordings")},
            "rrn": {"routes_dir": str(tmp / "routes"), "validation_radius": 0.5},
        },
    )


def intervals(chaos: Chaos, recorder: Recorder, end: float) -> dict[str, DroneRecord]:
    """Per drone: samples and received commands as seen, issues, and the fault intervals of the docstring
    of bench/chaos_invariants.py, from the faults as applied (an unrecovered one lasts to `end`)."""
    lease = CONTROLLER_LEASE_MS / 1000.0
    out: dict[str, DroneRecord] = {}
    for d in chaos.ids:
        rec = recorder.drones[d]
        rec.issued = list(chaos.flyer.issued[d])
        out[d] = rec
    for a in chaos.applied:
        f = a.fault
        back = a.recovered or end
        until = a.end if (f.kind == "stop" or f.kind == "sim") and a.end is not None else back
        if f.target.startswith("controller-"):
            d = f.target.split("-", 1)[1]
            loss = Interval(a.start, back, f.what, detect_s=lease)
            out[d].no_control += subtract(loss, recorder.repeats[d])
        elif f.target == "router":
            for d in chaos.ids:
                out[d].no_control.append(
                    Interval(a.start, back, f.what, detect_s=ZENOH_LEASE_S + ROUTER_CHECK_S)
                )
        elif f.target == "driver":
            for d in chaos.ids:
                out[d].unreachable.append(Interval(a.start, back if f.kind == "kill" else until, f.what))
        elif f.kind == "sim":
            kind = f.what.split(":", 1)[1]
            iv = Interval(a.start, a.end or end, f.what)
            if kind in LANDING_SIM_FAULTS:
                out[f.target].may_land.append(iv)
            if kind == "link_cut":
                out[f.target].unreachable.append(iv)
    return out


def soak(opts: Options) -> SoakResult:
    ids = [str(n) for n in range(1, opts.drones + 1)]
    schedule = make_schedule(opts.seed, opts.seconds, ids, opts.mean_gap_s)
    opts.out.parent.mkdir(parents=True, exist_ok=True)
    log_path = opts.out.with_suffix(".log")
    with tempfile.TemporaryDirectory(prefix="chaos-soak-") as tmp_name, open(log_path, "w") as log_file:
        tmp = Path(tmp_name)
        procs = Processes(tmp)
        run = start_run_all(tmp, opts.drones, stack_config(tmp, opts.seed))
        try:
            return _soak(opts, ids, schedule, run, procs, tmp, log_file, log_path)
        finally:
            run.stop(timeout=60.0)
            procs.stop_all()


def _soak(
    opts: Options,
    ids: list[str],
    schedule: list[Fault],
    run: RunAll,
    procs: Processes,
    tmp: Path,
    log_file: TextIO,
    log_path: Path,
) -> SoakResult:
    for fault in schedule:
        log_file.write(json.dumps({"schedule": fault.as_dict()}) + "\n")
    wait_for_port(run.port, 90.0)
    with zenoh.open(make_config(run.endpoint)) as session:
        recorder = Recorder(session, ids)
        flyer = Flyer(session, recorder, opts.seed, {d: False for d in ids})
        chaos = Chaos(run, procs, session, flyer, log_file)
        wanted = {keys.alive(d, s) for d in ids for s in SERVICES} | {
            keys.alive_control(d, f"pilot-{d}") for d in ids
        }
        wait_until(lambda: wanted <= chaos.tokens(), 120.0, interval=0.5, what="every presence token")
        wait_until(lambda: all(chaos._link_fresh(d) for d in ids), 60.0, interval=0.5, what="every link up")
        for t in chaos.threads:
            t.start()
        flyer.thread.start()
        start = time.time()
        chaos.say("start", seed=opts.seed, seconds=opts.seconds, drones=opts.drones, faults=len(schedule))
        log.info(
            "soak: %d faults over %.0f s, seed %d; log %s", len(schedule), opts.seconds, opts.seed, log_path
        )
        due: list[tuple[float, int, str, Fault | Applied]] = [
            (start + f.at, i, "start", f) for i, f in enumerate(schedule)
        ]
        heapq.heapify(due)
        n = len(due)
        while due:
            at, _, what, item = due[0]
            if time.time() < at:
                time.sleep(min(0.05, at - time.time()))
                continue
            heapq.heappop(due)
            if what == "start":
                assert isinstance(item, Fault)
                a = chaos.apply(item)
                if item.duration > 0:
                    n += 1
                    heapq.heappush(due, (at + item.duration, n, "end", a))
                else:
                    chaos.pend(a)
            else:
                assert isinstance(item, Applied)
                chaos.finish(item)
        rest = start + opts.seconds - time.time()
        if rest > 0:
            time.sleep(rest)
        deadline = time.time() + RECOVER_LIMIT_S + 5.0
        while chaos.open_faults() and time.time() < deadline:
            time.sleep(0.5)
        end = time.time()
        flyer.stop.set()
        chaos.stop.set()
        flyer.thread.join(5)
        for t in chaos.threads:
            t.join(5)
        recorder.close(end)
        chaos.say("end")
        with recorder.lock:
            drones = intervals(chaos, recorder, end)
            for rec in drones.values():
                rec.samples = [s for s in rec.samples if s.t <= end]
            bounds = Bounds(
                grace_s=GRACE_S,
                idle_limit_s=IDLE_LIMIT_S,
                watchdog_s=WATCHDOG_S,
                pacing_s=PACING_S,
                recover_s=RECOVER_S,
            )
            violations, seen = check(drones, bounds)
        violations += restart_violations(chaos, run)
        with recorder.lock:
            poses = {d: list(ts) for d, ts in recorder.poses.items()}
        for d in ids:
            violations += check_recordings(d, load_recordings(tmp / "recordings" / d), poses[d], seen)
        return summary(opts, schedule, chaos, flyer, violations, seen, end - start, log_path)


def load_recordings(folder: Path) -> list[Recording]:
    """The twin's trajectory files of one drone, as they are now (the open one included)."""
    out = []
    for path in sorted(folder.glob("*-trajectory.csv")):
        try:
            cut = complete_lines(path).cut_line is not None
            out.append(Recording(path.name, [row.t for row in load_trajectory(path)], cut))
        except (RecordingFileError, LineFileError) as exc:
            out.append(Recording(path.name, [], error=str(exc)))
    return out


def restart_violations(chaos: Chaos, run: RunAll) -> list[Violation]:
    out = [Violation("restart", "-", time.time(), line) for line in run.gave_up()]
    for a in chaos.applied:
        if a.recovered is None:
            out.append(
                Violation(
                    "restart" if a.fault.kind in ("kill", "stop") else "recovery",
                    a.fault.target,
                    a.start,
                    f"{a.fault.what} on {a.fault.target} at {a.start:.1f}: not back within {RECOVER_LIMIT_S:.0f} s of its end",
                )
            )
    return out


@dataclass(frozen=True)
class Recovery:
    """How long one kind of fault took to recover from, s after its end, over its `n` faults."""

    n: int
    p50: float
    p99: float
    max: float


@dataclass(frozen=True)
class ReportedBounds:
    grace_s: float = GRACE_S
    idle_limit_s: float = IDLE_LIMIT_S
    watchdog_s: float = WATCHDOG_S
    pacing_s: float = PACING_S
    recover_limit_s: float = RECOVER_LIMIT_S


@dataclass
class SoakResult:
    """bench/results/<name>.json (beside "machine")."""

    command: str
    seed: int
    seconds: float
    drones: int
    schedule_log: str
    faults_scheduled: int
    faults_injected: int
    faults_by_kind: dict[str, int]
    violations: int
    violations_by_kind: dict[str, int]
    violation_details: list[Violation]
    recovery_s_by_kind: dict[str, Recovery]
    observed: Observed
    flown: dict[str, int]
    bounds: ReportedBounds = field(default_factory=ReportedBounds)


def recovery(values_ms: list[float]) -> Recovery:
    p = percentiles(values_ms)
    return Recovery(len(values_ms), *(round(p[q] / 1000.0, 2) for q in ("p50", "p99", "max")))


def summary(
    opts: Options,
    schedule: list[Fault],
    chaos: Chaos,
    flyer: Flyer,
    violations: list[Violation],
    seen: Observed,
    elapsed: float,
    log_path: Path,
) -> SoakResult:
    by_kind: dict[str, int] = defaultdict(int)
    recovery_ms: dict[str, list[float]] = defaultdict(list)
    for a in chaos.applied:
        by_kind[a.fault.what] += 1
        if a.recovery_s is not None:
            recovery_ms[a.fault.what].append(a.recovery_s * 1000.0)
    v_kinds: dict[str, int] = defaultdict(int)
    for v in violations:
        v_kinds[v.kind] += 1
    return SoakResult(
        command=f"python -m bench.chaos_soak --seconds {opts.seconds:g} --drones {opts.drones} "
        f"--seed {opts.seed} --mean-gap {opts.mean_gap_s:g} --name {opts.name}",
        seed=opts.seed,
        seconds=round(elapsed, 1),
        drones=opts.drones,
        schedule_log=str(log_path.relative_to(ROOT)) if log_path.is_relative_to(ROOT) else str(log_path),
        faults_scheduled=len(schedule),
        faults_injected=sum(by_kind.values()),
        faults_by_kind=dict(sorted(by_kind.items())),
        violations=len(violations),
        violations_by_kind=dict(sorted(v_kinds.items())),
        violation_details=violations,
        recovery_s_by_kind={k: recovery(v) for k, v in sorted(recovery_ms.items())},
        observed=seen,
        flown=dict(sorted(flyer.counts.items())),
    )


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    opts = parse_args(argv)
    result = soak(opts)
    print_table(
        "faults injected and recovery (s after the fault's end)",
        ["fault", "n", "p50", "p99", "max"],
        [
            [k, n, *((r.p50, r.p99, r.max) if (r := result.recovery_s_by_kind.get(k)) else ("-",) * 3)]
            for k, n in result.faults_by_kind.items()
        ],
    )
    print(f"violations: {result.violations} {result.violations_by_kind}")
    for v in result.violation_details:
        print(f"  {v.kind} drone {v.drone} at {v.t:.1f}: {v.detail}")
    print(f"observed: {asdict(result.observed)}; flown: {result.flown}")
    opts.out.write_text(json.dumps({**asdict(result), "machine": machine()}, indent=2) + "\n")
    print(f"wrote {opts.out}")
    return 0 if result.violations == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
