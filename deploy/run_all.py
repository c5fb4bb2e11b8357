"""deploy/run_all.sh: the router, then every service of the stack, then teleop, under one supervisor.

The flags and the [stack] section of --config become a wiring.Layout; each
service's command line comes from deploy/wiring.py and runs under
deploy/supervisor.py (restarts within a budget; Ctrl-C / SIGTERM / SIGHUP
stop every process by pid, teleop first and the router last).

Standard library only, so that `run_all.sh --help` works before .venv exists.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn, TypeVar

from deploy.supervisor import POLL_S, STOP_GRACE_S, Spec, Supervisor, port_in_use
from deploy.wiring import (
    DEFAULT_LOCAL_IP,
    DEFAULT_SIM_IP,
    DEFAULT_VIZ_PORT,
    ROOT,
    SERVICES,
    SLICED,
    Layout,
    processes,
    service_argv,
)

V = TypeVar("V")

DEFAULT_PORT = 7447
DRIVER_STOP_GRACE_S = 15.0  # the driver lands flying drones on SIGTERM (its land_wait_s, default 10 s)

REAL_WARNING = """
!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!
!!  --real: NO SIMULATOR. The driver will talk to a REAL Tello over     !!
!!  Wi-Fi and commands will spin REAL propellers. Clear the area, keep  !!
!!  the drone in sight, and be ready to press Ctrl-C (the driver lands). !!
!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!
"""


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
    routes_dir: Path = ROOT / "routes"
    trajectory_dir: Path = ROOT / "recordings"
    map: str | None = None
    procs: int = 1  # processes of each of sim, driver and twin, each serving a slice of the ids


def parse_args(argv: list[str] | None = None) -> Options:
    parser = argparse.ArgumentParser(
        prog="run_all.sh",
        description="Start the tello-twin stack: tello-router, then sim, driver, twin and rrn "
        "(whichever exist, one process each serving every drone, or --procs N of sim, driver and twin), "
        "then teleop in the foreground. "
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
        "--procs",
        type=int,
        default=1,
        metavar="N",
        help=f"run each of {', '.join(SLICED)} as N processes, each serving a slice of the ids "
        "(logs/<service>.<k>.log), so that a large fleet uses every core (default 1)",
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
        "--map",
        metavar="FILE",
        help="GeoJSON map of the flying area for the sim, driver, twin and viewer (docs/map.md)",
    )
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
    data = _read_config(args.config)
    stack = _stack_section(data, args.config)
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
    if args.procs < 1:
        _fail("--procs must be at least 1")
    if args.procs > drones:
        _fail(f"--procs {args.procs} with {drones} drone(s): each process needs at least one drone")
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    for name in only or []:
        if name not in (*SERVICES, "teleop"):
            _fail(f"--only: unknown service {name!r} (choose from {', '.join((*SERVICES, 'teleop'))})")
    data_root = Path(args.log_dir).resolve().parent
    data_dirs = {
        field_name: _data_dir(data, args.config, section, name, default, data_root)
        for field_name, (section, name, default) in DATA_DIRS.items()
    }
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
        record_dir=data_dirs["record_dir"],
        routes_dir=data_dirs["routes_dir"],
        trajectory_dir=data_dirs["trajectory_dir"],
        map=str(Path(args.map).resolve()) if args.map else None,
        procs=args.procs,
    )


def _read_config(path: str | None) -> dict[str, object]:
    """The stack TOML, {} without one."""
    if path is None:
        return {}
    import tomllib

    try:
        return tomllib.loads(Path(path).read_text())
    except OSError as exc:
        _fail(f"--config {path}: cannot read: {exc.strerror}")
    except tomllib.TOMLDecodeError as exc:
        _fail(f"--config {path}: not valid TOML: {exc}")


# The directories the services write to: (section, field, default). A relative one goes beside the
# log dir, so that a second stack with its own --log-dir keeps its own flights, routes and CSVs.
DATA_DIRS = {
    "record_dir": ("recorder", "dir", "flights"),
    "routes_dir": ("rrn", "routes_dir", "routes"),
    "trajectory_dir": ("twin", "record_dir", "recordings"),
}


def _data_dir(
    data: dict[str, object], path: str | None, section: str, name: str, default: str, root: Path
) -> Path:
    table = data.get(section, {})
    value = table.get(name, default) if isinstance(table, dict) else default
    if not isinstance(value, str) or not value:
        _fail(f"--config {path} [{section}] {name}: expected a directory, got {value!r}")
    where = Path(value).expanduser()
    return where if where.is_absolute() else root / where


def _stack_section(data: dict[str, object], path: str | None) -> dict[str, object]:
    """The [stack] table of the stack TOML (the supervisor's own section), {} without one."""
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


def build_specs(
    opts: Options, zenoh_for: dict[str, str], router_config: str
) -> tuple[Spec, list[Spec], Spec | None]:
    """The router, the background services, and teleop (None when headless or not wanted)."""
    endpoint = f"{'tls' if opts.secure else 'tcp'}/127.0.0.1:{opts.port}"
    router = Spec(
        "router",
        [sys.executable, "-m", "deploy.router", "--config", router_config, "--listen", endpoint],
        retry_usage_errors=True,
    )
    layout = Layout(
        ids=[str(n) for n in range(1, opts.drones + 1)],
        sim_ip=opts.sim_ip,
        local_ip=opts.local_ip,
        real=opts.real,
        interfaces=opts.interfaces,
        drone_ips=opts.drone_ips,
        viz_port=opts.viz_port,
        record_dir=opts.record_dir,
        routes_dir=opts.routes_dir,
        trajectory_dir=opts.trajectory_dir,
        log_dir=opts.log_dir,
        config=opts.config,
        map=opts.map,
        procs=opts.procs,
    )
    wanted = opts.only or [*SERVICES, "teleop"]
    turned_off = {"sim": opts.real, "viz": opts.no_viz, "recorder": opts.no_record}
    services = [
        Spec(
            process,
            argv,
            stop_grace_s=DRIVER_STOP_GRACE_S if name == "driver" else STOP_GRACE_S,
        )
        for name in SERVICES
        if name in wanted and not turned_off.get(name, False)
        for process, argv in processes(name, layout, zenoh_for[name])
    ]
    teleop = None
    if not opts.headless and "teleop" in wanted:
        teleop = Spec("teleop", service_argv("teleop", layout, zenoh_for["teleop"]), foreground=True)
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
        # The recorder only reads: it uses the observer's credentials.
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
    per = f", {opts.procs} processes each of {', '.join(SLICED)}" if opts.procs > 1 else ""
    sup.say(
        f"{opts.drones} drone(s){per}, router {endpoint}{' (secure)' if opts.secure else ''}, "
        f"logs in {opts.log_dir}"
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
            if fg is not None and fg.given_up:
                # The cockpit refused to start or kept crashing: without it the stack would run on,
                # unseen, behind a terminal that shows nothing.
                sup.quiet = False
                sup.say(f"the cockpit cannot run (see {opts.log_dir / 'teleop-run.log'}): stopping")
                code = 1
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
