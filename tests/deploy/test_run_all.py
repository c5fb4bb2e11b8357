"""deploy/run_all.sh end to end on a private port and private addresses: start, restart, stop, run again."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from common.liveliness import alive_keys
from common.models import SimTruth
from deploy.run_all import Options, build_specs, parse_args
from deploy.supervisor import RestartBudget, Spec, Supervisor, port_in_use
from deploy.wiring import SERVICES
from tests.support import ROOT, Collector, client_config, free_tcp_port, wait_for_port, wait_until
from tests.support.run_all import RunAll, alive


@pytest.fixture
def runs(tmp_path: Path) -> Iterator[list[RunAll]]:
    started: list[RunAll] = []
    try:
        yield started
    finally:
        for run in started:
            run.stop()


def background_services() -> list[str]:
    return ["sim", "driver", "twin", "rrn"]


def tokens(endpoint: str) -> set[str]:
    with zenoh.open(client_config(endpoint)) as session:
        return alive_keys(session, "tello/*/alive/**", timeout=1.0)


@pytest.mark.timeout(90)
def test_run_all_restarts_crashes_stops_everything_on_sigint_and_runs_again(
    tmp_path: Path, runs: list[RunAll]
):
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    services = background_services()
    run = RunAll(tmp_path, "--headless", "--drones", "2", port=port)
    runs.append(run)
    wait_for_port(port, 60.0)
    wait_until(lambda: all(run.pids(s) for s in services), 30.0, what=f"{services} started")
    assert "logs in" in run.output()
    assert "teleop" not in [n for n, _ in run.started()]
    for name in ["router", *services]:
        assert (run.log_dir / f"{name}.log").exists()
    presence = {f"tello/{i}/alive/{s}" for i in ("1", "2") for s in services}
    wait_until(lambda: presence <= tokens(endpoint), 30.0, what=f"presence tokens {presence}")
    if {"sim", "driver"} <= set(services):
        # A command for drone 2 flies drone 2 only.
        with zenoh.open(client_config(endpoint)) as session:
            truth = Collector(session, "tello/*/sim/truth", SimTruth)
            wait_until(
                lambda: {t.id for t in truth.snapshot()} == {"1", "2"}, 15.0, what="truth of both drones"
            )
            session.put("tello/2/cmd", b"takeoff")
            truth.wait_for(lambda t: t.id == "2" and t.flying and t.z > 0.5, 20.0, what="drone 2 flying")
            assert not any(t.flying for t in truth.snapshot() if t.id == "1")

    # A crashed router comes back on the same port.
    os.kill(run.pids("router")[0], signal.SIGKILL)
    wait_until(lambda: len(run.pids("router")) == 2, 15.0, what="router restarted")
    wait_for_port(port, 15.0)
    assert "router (pid" in run.output() and "restarting" in run.output()
    # A crashed service comes back too (and so does its presence).
    for name in services[:1]:
        os.kill(run.pids(name)[0], signal.SIGKILL)
        wait_until(lambda: len(run.pids(name)) == 2, 15.0, what=f"{name} restarted")
    wait_until(lambda: presence <= tokens(endpoint), 30.0, what="presence after the restarts")

    # Ctrl-C stops every process it started, and the port is free again.
    os.kill(run.popen.pid, signal.SIGINT)
    assert run.popen.wait(20) == 0
    pids = [pid for _, pid in run.started()]
    assert pids and not [p for p in pids if alive(p)]
    assert "all processes stopped" in run.output()

    # Right after, a second run (no --headless, no terminal: headless by itself) gets the same port.
    again = RunAll(tmp_path, "--drones", "2", port=port)
    runs.append(again)
    wait_until(lambda: again.pids("router"), 30.0, what="second router")
    wait_for_port(port, 30.0)
    assert "no terminal: running headless" in again.output()
    wait_until(lambda: all(again.pids(s) for s in services), 30.0, what="second run's services")
    # Even when the supervisor is killed outright, its children do not outlive it.
    children = [pid for _, pid in again.started()]
    os.kill(again.popen.pid, signal.SIGKILL)
    again.popen.wait(5)
    wait_until(lambda: not [p for p in children if alive(p)], 15.0, what="children gone after SIGKILL")
    wait_until(lambda: not port_in_use(port), 10.0, what="port free")


def test_run_all_help_documents_every_flag():
    out = subprocess.run(
        ["bash", str(ROOT / "deploy" / "run_all.sh"), "--help"],
        capture_output=True,
        text=True,
        timeout=30,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 0
    for flag in (
        "--drones",
        "--headless",
        "--real",
        "--interface",
        "--secure",
        "--config",
        "--port",
        "--sim-ip",
        "--local-ip",
        "--log-dir",
        "--max-restarts",
    ):
        assert flag in out.stdout


def test_run_all_refuses_a_busy_port(tmp_path: Path, runs: list[RunAll]):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        run = RunAll(tmp_path, "--headless", port=s.getsockname()[1])
        runs.append(run)
        assert run.popen.wait(60) == 2
    assert "already in use" in run.output()


def test_restart_budget_gives_up_after_k_restarts_within_the_window():
    budget = RestartBudget(max_restarts=3, window_s=60.0)
    assert [budget.allow(t) for t in (0.0, 1.0, 2.0, 3.0)] == [True, True, True, False]
    assert budget.allow(61.5)  # the first restart has left the window


def opts(**changes: object) -> Options:
    base = dict(
        drones=3,
        headless=False,
        real=False,
        secure=False,
        config="/x/stack.toml",
        port=7500,
        sim_ip="127.9.1.1",
        local_ip="127.9.2.1",
        log_dir=Path("/tmp"),
        only=None,
        max_restarts=5,
        restart_window=60.0,
    )
    base.update(changes)
    return Options(**base)  # type: ignore[arg-type]


def test_every_service_serves_all_drones_with_the_stack_config():
    zenoh_for = {n: "tcp/127.0.0.1:7500" for n in (*SERVICES, "teleop")}
    router, services, teleop = build_specs(opts(), zenoh_for, "deploy/router.json5")
    assert router.argv[-2:] == ["--listen", "tcp/127.0.0.1:7500"]
    for spec in services:
        if spec.name != "recorder":  # the recorder keeps every key of every drone
            assert spec.argv[spec.argv.index("--drones") + 1] == "3"
        assert spec.argv[-2:] == ["--config", "/x/stack.toml"]
    by_name = {s.name: s.argv for s in services}
    if "driver" in by_name:
        assert "--drone-ip" in by_name["driver"] and "127.9.1.1" in by_name["driver"]
    if teleop is not None:
        assert teleop.argv[teleop.argv.index("--id") + 1 :][:3] == ["1", "2", "3"]


def test_real_mode_has_no_simulator_and_a_real_driver():
    zenoh_for = {n: "e" for n in (*SERVICES, "teleop")}
    _, services, _ = build_specs(opts(real=True, headless=True), zenoh_for, "r")
    assert "sim" not in [s.name for s in services]
    for spec in services:
        if spec.name == "driver":
            assert "--real" in spec.argv and "--drone-ip" not in spec.argv


def test_real_fleet_gives_the_driver_one_interface_per_drone():
    zenoh_for = {n: "e" for n in (*SERVICES, "teleop")}
    o = parse_args(["--real", "--headless", "--interface", "wlan1", "wlan2", "wlan3"])
    assert o.drones == 3
    _, services, _ = build_specs(o, zenoh_for, "r")
    driver = next(s.argv for s in services if s.name == "driver")
    assert driver[driver.index("--interface") + 1 :][:3] == ["wlan1", "wlan2", "wlan3"]
    assert "--real" in driver and driver[driver.index("--drones") + 1] == "3"


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--interface", "wlan1"], "--real"),
        (["--real", "--drones", "2", "--interface", "wlan1", "wlan2", "wlan3"], "one interface per drone"),
    ],
)
def test_run_all_refuses_interfaces_it_cannot_use(
    argv: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert named in capsys.readouterr().err


def test_the_viewer_and_the_recorder_start_unless_turned_off():
    zenoh_for = {n: "e" for n in (*SERVICES, "teleop")}
    _, services, _ = build_specs(opts(headless=True, viz_port=9000), zenoh_for, "r")
    by_name = {s.name: s.argv for s in services}
    assert by_name["viz"][by_name["viz"].index("--viz-port") + 1] == "9000"
    assert "recorder" in by_name
    _, services, _ = build_specs(opts(headless=True, no_viz=True, no_record=True), zenoh_for, "r")
    assert not {"viz", "recorder"} & {s.name for s in services}


def run_until(sup: Supervisor, done: Callable[[], bool], timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, "supervisor did not get there"
        sup.poll(time.monotonic())
        time.sleep(0.05)


def test_a_crashing_process_is_restarted_within_budget_and_a_refusing_one_is_not(tmp_path: Path):
    out = io.StringIO()
    sup = Supervisor(tmp_path, max_restarts=2, restart_window=60.0, out=out)
    crash = sup.add(Spec("crash", [sys.executable, "-c", "raise SystemExit(1)"]))
    refuse = sup.add(
        Spec("refuse", [sys.executable, "-c", "print('error: bad config field x'); raise SystemExit(2)"])
    )
    try:
        run_until(sup, lambda: crash.given_up and refuse.given_up)
    finally:
        sup.stop_all()
    assert crash.starts == 3  # the first start and two restarts
    assert refuse.starts == 1
    text = out.getvalue()
    assert "giving up after 2 restarts" in text
    assert "refuse refused to start (bad flags or config, not restarted): error: bad config field x" in text
    assert (tmp_path / "crash.log").read_text().count("=====") == 3


def test_a_map_goes_to_every_service_that_reads_one_and_to_no_other(tmp_path: Path):
    room = tmp_path / "room.geojson"
    zenoh_for = {n: "e" for n in (*SERVICES, "teleop")}
    _, services, _ = build_specs(opts(headless=True, map=str(room)), zenoh_for, "r")
    given = {s.name for s in services if "--map" in s.argv and s.argv[s.argv.index("--map") + 1] == str(room)}
    assert given == {"sim", "driver", "twin", "viz"}
    _, services, _ = build_specs(opts(headless=True), zenoh_for, "r")
    assert not any("--map" in s.argv for s in services)


def _dir_flag(argv: list[str], flag: str) -> Path:
    return Path(argv[argv.index(flag) + 1])


def test_flights_routes_and_trajectories_go_beside_the_log_dir_unless_the_config_names_them(tmp_path: Path):
    zenoh_for = {n: "e" for n in (*SERVICES, "teleop")}
    own = tmp_path / "stack-b"
    _, services, _ = build_specs(parse_args(["--headless", "--log-dir", str(own / "logs")]), zenoh_for, "r")
    by_name = {s.name: s.argv for s in services}
    assert _dir_flag(by_name["recorder"], "--dir") == own / "flights"
    assert _dir_flag(by_name["rrn"], "--routes-dir") == own / "routes"
    assert _dir_flag(by_name["twin"], "--record-dir") == own / "recordings"

    config = tmp_path / "tello.toml"
    config.write_text(f'[rrn]\nroutes_dir = "{tmp_path / "shared-routes"}"\n[twin]\nrecord_dir = "csv"\n')
    argv = ["--headless", "--log-dir", str(own / "logs"), "--config", str(config)]
    _, services, _ = build_specs(parse_args(argv), zenoh_for, "r")
    by_name = {s.name: s.argv for s in services}
    assert _dir_flag(by_name["rrn"], "--routes-dir") == tmp_path / "shared-routes"
    assert _dir_flag(by_name["twin"], "--record-dir") == own / "csv"


def test_the_recorder_starts_first_so_that_it_stops_after_the_driver_has_landed_the_drones():
    names = [
        s.name for s in build_specs(opts(headless=True), {n: "e" for n in (*SERVICES, "teleop")}, "r")[1]
    ]
    assert names[0] == "recorder" and names.index("recorder") < names.index("driver") < names.index("twin")
