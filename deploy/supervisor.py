"""The process supervisor behind deploy/run_all.sh: router, then every service that exists, then teleop.

It starts each background process in its own session with its log in
logs/<name>.log (teleop runs in the foreground, on the terminal), restarts
a process that dies (a bounded number of times within a window), and on
Ctrl-C / SIGTERM / SIGHUP stops every process it started, by pid:
SIGTERM first, SIGKILL after a grace period. Children also get SIGTERM from
the kernel if the supervisor itself is killed (PR_SET_PDEATHSIG), so nothing
is left behind.

Standard library only, so that `run_all.sh --help` works before .venv exists.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn, TextIO, TypeVar

V = TypeVar("V")  # the type of one [stack] setting
ROOT = Path(__file__).resolve().parents[1]
SERVICES = ("sim", "driver", "twin", "rrn", "viz", "recorder")
DEFAULT_PORT = 7447
DEFAULT_SIM_IP = "127.0.1.1"
DEFAULT_LOCAL_IP = "127.0.2.1"
DEFAULT_VIZ_PORT = 8765  # the Foxglove app's default
STOP_GRACE_S = 5.0
DRIVER_STOP_GRACE_S = 15.0  # the driver lands flying drones on SIGTERM (its land_wait_s, default 10 s)
POLL_S = 0.2
RESTART_DELAY_S = 1.0
USAGE_ERROR = 2  # exit code of common.cli.fail and argparse: restarting cannot help
_PR_SET_PDEATHSIG = 1

REAL_WARNING = """
!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!
!!  --real: NO SIMULATOR. The driver will talk to a REAL Tello over     !!
!!  Wi-Fi and commands will spin REAL propellers. Clear the area, keep  !!
!!  the drone in sight, and be ready to press Ctrl-C (the driver lands). !!
!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!
"""


class RestartBudget:
    """At most `max_restarts` restarts within any `window_s` seconds (clock injected by the caller)."""

    def __init__(self, max_restarts: int, window_s: float):
        self.max_restarts = max_restarts
        self.window_s = window_s
        self._times: deque[float] = deque()

    def allow(self, now: float) -> bool:
        """Record a restart at `now` if the budget allows it; False means give up."""
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()
        if len(self._times) >= self.max_restarts:
            return False
        self._times.append(now)
        return True


@dataclass
class Spec:
    """How to start one supervised process."""

    name: str
    argv: list[str]
    foreground: bool = False  # teleop: owns the terminal (all of stdin/stdout/stderr) and writes its own log
    stop_grace_s: float = STOP_GRACE_S  # SIGKILL after this long without exiting
    retry_usage_errors: bool = False  # the router: a port still held for a moment is worth another try


@dataclass
class Child:
    spec: Spec
    budget: RestartBudget
    popen: subprocess.Popen[bytes] | None = None
    restart_at: float | None = None
    given_up: bool = False
    finished: bool = False  # the foreground process quit on its own (exit code 0)
    starts: int = 0


@dataclass
class Options:
    drones: int
    headless: bool
    real: bool
    secure: bool
    config: str | None
    port: int
    sim_ip: str
    local_ip: str
    log_dir: Path
    only: list[str] | None
    max_restarts: int
    restart_window: float
    extra_env: dict[str, str] = field(default_factory=dict)
    interfaces: list[str] = field(default_factory=list)  # --real: one Wi-Fi adapter per drone
    drone_ips: list[str] = field(default_factory=list)  # station mode: one address per drone
    viz_port: int = DEFAULT_VIZ_PORT
    no_viz: bool = False
    no_record: bool = False
    record_dir: Path = ROOT / "flights"


def parse_args(argv: list[str] | None = None) -> Options:
    parser = argparse.ArgumentParser(
        prog="run_all.sh",
        description="Start the tello-twin stack: tello-router, then sim, driver, twin and rrn "
        "(whichever exist, one process each serving every drone), then teleop in the foreground. "
        "Crashed processes are restarted (bounded); Ctrl-C or SIGTERM stops everything.",
    )
    parser.add_argument(
        "--drones",
        type=int,
        default=None,
        metavar="N",
        help="number of drones, ids 1..N (default 1, or [stack] drones in --config)",
    )
    parser.add_argument(
        "--headless",
        action="store_true",
        help="no teleop: run the services and wait for Ctrl-C (automatic without a terminal)",
    )
    parser.add_argument(
        "--real", action="store_true", help="fly a REAL Tello: no simulator, driver --real (prints a warning)"
    )
    parser.add_argument(
        "--interface",
        nargs="+",
        metavar="NAME",
        help="with --real: one Wi-Fi adapter per drone, in the order of the ids (plain Tellos, all at "
        "192.168.10.1; ids 1..N for N names); needs root or CAP_NET_RAW (docs/deploy.md)",
    )
    parser.add_argument(
        "--drone-ip",
        nargs="+",
        metavar="IP",
        help="station mode: one address per drone, in the order of the ids (Tello EDUs on one Wi-Fi "
        "network after `ap`, with --real; loopback addresses for the simulator); ids 1..N for N addresses",
    )
    parser.add_argument(
        "--secure",
        action="store_true",
        help="mutual TLS, user/password authentication and per-drone access control "
        "(deploy/secure/; CA, certificates and credentials created on first run)",
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="stack TOML file passed to every service (each reads its own section; "
        "[stack] sets drones, port, sim_ip, local_ip)",
    )
    parser.add_argument(
        "--port", type=int, default=None, help=f"router TCP port on 127.0.0.1 (default {DEFAULT_PORT})"
    )
    parser.add_argument(
        "--sim-ip",
        default=None,
        metavar="BASE",
        help=f"address of simulated drone 1; drone n at BASE+n-1 (default {DEFAULT_SIM_IP})",
    )
    parser.add_argument(
        "--local-ip",
        default=None,
        metavar="BASE",
        help=f"driver's local address for drone 1; drone n at BASE+n-1 (default {DEFAULT_LOCAL_IP})",
    )
    parser.add_argument(
        "--log-dir",
        default=str(ROOT / "logs"),
        metavar="DIR",
        help="where logs/<service>.log go (default: logs/)",
    )
    parser.add_argument(
        "--only",
        metavar="NAMES",
        help=f"comma-separated subset of services to start ({','.join(SERVICES)},teleop)",
    )
    parser.add_argument(
        "--viz-port",
        type=int,
        default=DEFAULT_VIZ_PORT,
        metavar="PORT",
        help=f"Foxglove WebSocket port of the viewer bridge on 127.0.0.1 (default {DEFAULT_VIZ_PORT})",
    )
    parser.add_argument("--no-viz", action="store_true", help="do not start the Foxglove viewer bridge")
    parser.add_argument(
        "--no-record",
        action="store_true",
        help="do not start the flight recorder (its MCAP files go to flights/ beside the log dir)",
    )
    parser.add_argument(
        "--max-restarts",
        type=int,
        default=5,
        metavar="K",
        help="give up on a process after K restarts within --restart-window (default 5)",
    )
    parser.add_argument(
        "--restart-window",
        type=float,
        default=60.0,
        metavar="S",
        help="restart budget window in seconds (default 60)",
    )
    args = parser.parse_args(argv)
    stack = _stack_section(args.config)
    interfaces: list[str] = args.interface or []
    drone_ips: list[str] = args.drone_ip or []
    if interfaces and not args.real:
        _fail("--interface is for --real (a plain Tello on each adapter); the simulator needs none")
    if interfaces and drone_ips:
        _fail("--interface (plain Tellos, one adapter each) and --drone-ip (station mode) exclude each other")
    if drone_ips:
        twice = sorted({ip for ip in drone_ips if drone_ips.count(ip) > 1})
        if twice:
            _fail(
                f"--drone-ip: {', '.join(twice)} given twice: in station mode each drone has its own address"
            )
        drones = len(drone_ips) if args.drones is None else args.drones
        if drones != len(drone_ips):
            _fail(f"--drones {drones} with {len(drone_ips)} --drone-ip address(es): give one per drone")
    elif interfaces:
        drones = len(interfaces) if args.drones is None else args.drones
        if drones != len(interfaces):
            _fail(
                f"--drones {drones} with {len(interfaces)} --interface name(s): give one interface per drone"
            )
    else:
        drones = _pick(args.drones, stack, "drones", 1, int)
    if drones < 1:
        _fail("--drones must be at least 1")
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    for name in only or []:
        if name not in (*SERVICES, "teleop"):
            _fail(f"--only: unknown service {name!r} (choose from {', '.join((*SERVICES, 'teleop'))})")
    return Options(
        drones=drones,
        headless=args.headless,
        real=args.real,
        secure=args.secure,
        config=str(Path(args.config).resolve()) if args.config else None,
        port=_pick(args.port, stack, "port", DEFAULT_PORT, int),
        sim_ip=_pick(args.sim_ip, stack, "sim_ip", DEFAULT_SIM_IP, str),
        local_ip=_pick(args.local_ip, stack, "local_ip", DEFAULT_LOCAL_IP, str),
        log_dir=Path(args.log_dir).resolve(),
        only=only,
        max_restarts=args.max_restarts,
        restart_window=args.restart_window,
        interfaces=interfaces,
        drone_ips=drone_ips,
        viz_port=args.viz_port,
        no_viz=args.no_viz,
        no_record=args.no_record,
        record_dir=Path(args.log_dir).resolve().parent / "flights",
    )


def _stack_section(path: str | None) -> dict[str, object]:
    """The [stack] table of the stack TOML (the supervisor's own section), {} without one."""
    if path is None:
        return {}
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as exc:
        _fail(f"--config {path}: cannot read: {exc.strerror}")
    except tomllib.TOMLDecodeError as exc:
        _fail(f"--config {path}: not valid TOML: {exc}")
    stack = data.get("stack", {})
    if not isinstance(stack, dict):
        _fail(f"--config {path}: [stack] must be a table")
    unknown = set(stack) - {"drones", "port", "sim_ip", "local_ip"}
    if unknown:
        _fail(f"--config {path} [stack]: unknown field(s) {', '.join(sorted(unknown))}")
    return stack


def _pick(flag: V | None, stack: dict[str, object], name: str, default: V, kind: type[V]) -> V:
    if flag is not None:
        return flag
    value = stack.get(name, default)
    if not isinstance(value, kind) or isinstance(value, bool):
        _fail(f"[stack] {name}: expected {kind.__name__}, got {value!r}")
    return value


def _fail(message: str) -> NoReturn:
    print(f"run_all: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def service_exists(name: str) -> bool:
    return (ROOT / "services" / name / "__main__.py").is_file()


def _set_pdeathsig() -> None:
    """In the child: get SIGTERM if the supervisor dies, so that no orphan survives it."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def port_in_use(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.3)
        return s.connect_ex(("127.0.0.1", port)) == 0


class Supervisor:
    """Owns every child process: start, restart on crash within budget, stop all by pid."""

    def __init__(self, log_dir: Path, max_restarts: int, restart_window: float, out: TextIO = sys.stdout):
        self.log_dir = log_dir
        self.max_restarts = max_restarts
        self.restart_window = restart_window
        self.out = out
        self.children: list[Child] = []
        self.stopping = False
        self.quiet = False  # while the cockpit owns the screen, events go to run_all.log only
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log = open(log_dir / "run_all.log", "a", buffering=1)

    def say(self, message: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} run_all: {message}"
        if not self.quiet:
            print(line, file=self.out, flush=True)
        self._log.write(line + "\n")

    def add(self, spec: Spec) -> Child:
        child = Child(spec, RestartBudget(self.max_restarts, self.restart_window))
        self.children.append(child)
        self._start(child)
        return child

    def _start(self, child: Child) -> None:
        spec = child.spec
        log_path = self.log_dir / f"{spec.name}.log"
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        if spec.foreground:
            popen = subprocess.Popen(spec.argv, cwd=ROOT, env=env, preexec_fn=_set_pdeathsig)
        else:
            log = open(log_path, "ab")
            log.write(
                f"===== {time.strftime('%Y-%m-%d %H:%M:%S')} start #{child.starts + 1}: {' '.join(spec.argv)}\n".encode()
            )
            log.flush()
            popen = subprocess.Popen(
                spec.argv,
                cwd=ROOT,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
                preexec_fn=_set_pdeathsig,
            )
            log.close()
        child.popen = popen
        child.starts += 1
        child.restart_at = None
        where = "in the foreground" if spec.foreground else f"log {log_path}"
        self.say(f"started {spec.name} (pid {popen.pid}), {where}")

    def poll(self, now: float) -> None:
        """Notice exits and (re)start what is due; call every POLL_S seconds."""
        for child in self.children:
            if self.stopping or child.given_up or child.finished:
                continue
            if child.restart_at is not None:
                if now >= child.restart_at:
                    self._start(child)
                continue
            assert child.popen is not None
            code = child.popen.poll()
            if code is None:
                continue
            name = child.spec.name
            if child.spec.foreground and code == 0:
                child.finished = True
            elif code == USAGE_ERROR and not child.spec.retry_usage_errors:
                child.given_up = True
                self.say(
                    f"{name} refused to start (bad flags or config, not restarted): {self.last_line(name)}"
                )
            elif child.budget.allow(now):
                self.say(
                    f"{name} (pid {child.popen.pid}) exited with code {code}; restarting "
                    f"(see {self.log_dir / (name + '.log')})"
                )
                child.restart_at = now + RESTART_DELAY_S
            else:
                child.given_up = True
                self.say(
                    f"{name} exited with code {code}; giving up after {self.max_restarts} restarts "
                    f"within {self.restart_window:g} s (see {self.log_dir / (name + '.log')})"
                )

    def last_line(self, name: str) -> str:
        """The last line of a service's log: the one-line error of a service that refused to start."""
        try:
            lines = (self.log_dir / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return "(no log)"
        return lines[-1] if lines else "(empty log)"

    def child(self, name: str) -> Child | None:
        return next((c for c in self.children if c.spec.name == name), None)

    def stop_all(self) -> None:
        """Stop every child, one after the other in reverse start order (teleop first, router last).

        One at a time, so that the driver can still land its drones while the
        simulator (started before it) keeps answering.
        """
        self.stopping = True
        for child in sorted(reversed(self.children), key=lambda c: not c.spec.foreground):
            popen = child.popen
            if popen is None or popen.poll() is not None:
                continue
            _signal(popen, signal.SIGTERM)
            try:
                popen.wait(child.spec.stop_grace_s)
            except subprocess.TimeoutExpired:
                self.say(
                    f"{child.spec.name} (pid {popen.pid}) ignored SIGTERM for {child.spec.stop_grace_s:g} s: SIGKILL"
                )
                _signal(popen, signal.SIGKILL)
                popen.wait(5)
        self.say("all processes stopped")
        self._log.close()


def _signal(popen: subprocess.Popen[bytes], sig: int) -> None:
    try:
        popen.send_signal(sig)
    except ProcessLookupError:
        pass


def build_specs(
    opts: Options, zenoh_for: dict[str, str], router_config: str
) -> tuple[Spec, list[Spec], Spec | None]:
    """The router, the background services that exist, and teleop (None when headless or absent)."""
    py = sys.executable
    endpoint = f"{'tls' if opts.secure else 'tcp'}/127.0.0.1:{opts.port}"
    router = Spec(
        "router",
        [py, "-m", "deploy.router", "--config", router_config, "--listen", endpoint],
        retry_usage_errors=True,
    )
    wanted = opts.only or [*SERVICES, "teleop"]
    common_flags = ["--config", opts.config] if opts.config else []
    ids = [str(n) for n in range(1, opts.drones + 1)]
    per_service: dict[str, list[str]] = {
        "sim": ["--drones", str(opts.drones)]
        + (["--drone-ip", *opts.drone_ips] if opts.drone_ips else ["--ip", opts.sim_ip]),
        "driver": ["--drones", str(opts.drones)]
        + (["--real"] if opts.real else ["--local-ip", opts.local_ip])
        + (
            ["--drone-ip", *opts.drone_ips]
            if opts.drone_ips
            else []
            if opts.real
            else ["--drone-ip", opts.sim_ip]
        )
        + (["--interface", *opts.interfaces] if opts.interfaces else []),
        "twin": ["--drones", str(opts.drones)],
        "rrn": ["--drones", str(opts.drones)],
        "viz": ["--drones", str(opts.drones), "--viz-port", str(opts.viz_port)],
        "recorder": ["--dir", str(opts.record_dir)],  # records every key of every drone
    }
    turned_off = {"sim": opts.real, "viz": opts.no_viz, "recorder": opts.no_record}
    services = []
    for name in SERVICES:
        if name not in wanted or not service_exists(name) or turned_off.get(name, False):
            continue
        services.append(
            Spec(
                name,
                [py, "-m", f"services.{name}", *per_service[name], "--zenoh", zenoh_for[name], *common_flags],
                stop_grace_s=DRIVER_STOP_GRACE_S if name == "driver" else STOP_GRACE_S,
            )
        )
    teleop = None
    if not opts.headless and "teleop" in wanted and service_exists("teleop"):
        teleop = Spec(
            "teleop",
            [
                py,
                "-m",
                "services.teleop",
                "--id",
                *ids,
                "--zenoh",
                zenoh_for["teleop"],
                "--log-dir",
                str(opts.log_dir),
                *common_flags,
            ],
            foreground=True,
        )
    return router, services, teleop


def main(argv: list[str] | None = None) -> int:
    opts = parse_args(argv)
    if not opts.headless and not (sys.stdin.isatty() and sys.stdout.isatty()):
        print("run_all: no terminal: running headless (no teleop)", flush=True)
        opts.headless = True
    if opts.real:
        print(REAL_WARNING, flush=True)
    if port_in_use(opts.port):
        _fail(
            f"tcp/127.0.0.1:{opts.port} is already in use (another run_all.sh or router?); "
            "stop it or pick another --port"
        )
    endpoint = f"tcp/127.0.0.1:{opts.port}"
    if opts.secure:
        from deploy import secure_setup

        try:
            pilots = secure_setup.pilots_from_config(Path(opts.config) if opts.config else None)
        except secure_setup.RightsError as exc:
            _fail(str(exc))
        files = secure_setup.ensure(ROOT / "deploy" / "secure", opts.port, pilots=pilots)
        endpoint = files.endpoint
        router_config = str(files.router)
        # The viewer and the recorder only read: they use the observer's credentials.
        zenoh_for = {
            name: str(files.clients.get(name, files.clients["observer"])) for name in (*SERVICES, "teleop")
        }
        print(
            f"run_all: secure mode: router {files.router}; operator config {files.clients['operator']}, "
            f"observer config {files.clients['observer']}",
            flush=True,
        )
    else:
        router_config = str(ROOT / "deploy" / "router.json5")
        zenoh_for = {name: endpoint for name in (*SERVICES, "teleop")}

    stop_requested: list[int] = []

    def on_signal(signum: int, frame: object) -> None:
        stop_requested.append(signum)

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)

    sup = Supervisor(opts.log_dir, opts.max_restarts, opts.restart_window)
    router, services, teleop = build_specs(opts, zenoh_for, router_config)
    missing = [s for s in SERVICES if not service_exists(s)]
    sup.say(
        f"{opts.drones} drone(s), router {endpoint}{' (secure)' if opts.secure else ''}, "
        f"logs in {opts.log_dir}" + (f"; not built yet: {', '.join(missing)}" if missing else "")
    )
    code = 0
    try:
        sup.add(router)
        _wait_for_router(sup, opts.port, stop_requested)
        for spec in services:
            sup.add(spec)
        if teleop:
            sup.say(
                f"starting the cockpit (quit it to stop everything); events go to {opts.log_dir / 'run_all.log'}"
            )
            sup.quiet = True
        fg = sup.add(teleop) if teleop else None
        if fg is None:
            sup.say("running; Ctrl-C stops everything")
        while not stop_requested:
            sup.poll(time.monotonic())
            r = sup.child("router")
            if r is not None and r.given_up:
                sup.say("the router cannot be kept running: stopping")
                code = 1
                break
            if fg is not None and fg.finished:
                sup.say("teleop quit: stopping")
                break
            time.sleep(POLL_S)
    finally:
        sup.quiet = False
        if stop_requested:
            sup.say(f"got {signal.Signals(stop_requested[0]).name}: stopping")
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)
        sup.stop_all()
    return code


def _wait_for_router(sup: Supervisor, port: int, stop_requested: list[int], timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not port_in_use(port):
        if stop_requested:
            return
        sup.poll(time.monotonic())
        r = sup.child("router")
        if (r is not None and r.given_up) or time.monotonic() > deadline:
            raise SystemExit(
                f"run_all: error: the router did not start on port {port}; see {sup.log_dir / 'router.log'}"
            )
        time.sleep(0.05)


if __name__ == "__main__":
    raise SystemExit(main())
