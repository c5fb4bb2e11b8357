"""run_all.sh --procs N: sim, driver and twin as N processes each, every one serving a slice of the ids."""

from __future__ import annotations

import pytest

from common import keys
from common.cli import parse_id_ranges
from common.models import Pose, SimTruth
from deploy.run_all import build_specs, parse_args
from deploy.wiring import SERVICES, SLICED, Layout, processes
from tests.support import Collector, private_loopback_base, wait_until

ZENOH_FOR = {n: "e" for n in (*SERVICES, "teleop")}


def _ids_of(argv: list[str]) -> list[str]:
    if "--drones" in argv:
        return [str(n) for n in range(1, int(argv[argv.index("--drones") + 1]) + 1)]
    if "--ids" in argv:
        return parse_id_ranges(argv[argv.index("--ids") + 1])
    return _values(argv, "--id")


def _values(argv: list[str], flag: str) -> list[str]:
    rest = argv[argv.index(flag) + 1 :]
    return rest[: next((k for k, a in enumerate(rest) if a.startswith("--")), len(rest))]


def test_each_sliced_service_runs_n_processes_that_serve_every_id_once():
    o = parse_args(["--headless", "--drones", "1000", "--procs", "3"])
    _, services, _ = build_specs(o, ZENOH_FOR, "r")
    by_name = {s.name: s.argv for s in services}
    for name in SLICED:
        slices = [_ids_of(by_name[f"{name}.{k}"]) for k in (1, 2, 3)]
        assert name not in by_name
        assert sum(slices, []) == [str(n) for n in range(1, 1001)]
        assert [len(s) for s in slices] == [333, 333, 334]
    assert by_name["sim.2"][by_name["sim.2"].index("--ids") + 1] == "334-666"
    # The services that are not per frame stay one process serving the whole fleet.
    assert _ids_of(by_name["rrn"]) == [str(n) for n in range(1, 1001)]
    assert "viz" in by_name and "viz.1" not in by_name


def test_station_mode_addresses_are_sliced_with_their_ids():
    layout = Layout(ids=["1", "2", "3"], drone_ips=["127.0.9.5", "127.0.9.6", "127.0.9.7"], procs=2)
    (_, first), (_, second) = processes("driver", layout, "e")
    assert _values(first, "--drone-ip") == ["127.0.9.5"]
    assert _values(second, "--drone-ip") == ["127.0.9.6", "127.0.9.7"]
    assert _ids_of(second) == ["2", "3"]


@pytest.mark.parametrize(
    ("argv", "named"),
    [(["--procs", "0"], "at least 1"), (["--drones", "2", "--procs", "3"], "at least one drone")],
)
def test_run_all_refuses_procs_it_cannot_use(argv, named, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(["--headless", *argv])
    assert exc.value.code == 2
    assert named in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_a_fleet_split_over_two_processes_of_each_service_flies_every_drone(
    procs, router, zsession, tmp_path
):
    ids = ["1", "2", "3", "4"]
    layout = Layout(
        ids=ids,
        sim_ip=private_loopback_base(),
        local_ip=private_loopback_base(),
        record_dir=tmp_path / "rec",
        log_dir=tmp_path,
        procs=2,
    )
    poses = Collector(zsession, keys.twin_pose(keys.ANY), Pose)
    truths = Collector(zsession, keys.sim_truth(keys.ANY), SimTruth)
    for name in SLICED:
        for process, argv in processes(name, layout, router):
            extra = ["--record-dir", str(tmp_path / "rec")] if name == "twin" else []
            procs.start(process, *argv[1:], *extra)
    wait_until(
        lambda: {p.id for p in poses.snapshot() if not p.stale} == set(ids),
        60.0,
        what="a fresh pose of every drone, from both twin processes",
    )
    for drone in ("1", "4"):  # one drone of each slice: driver k talks to sim k
        zsession.put(keys.cmd(drone), "takeoff")
    wait_until(
        lambda: {t.id for t in truths.snapshot() if t.flying and t.z > 0.5} >= {"1", "4"},
        40.0,
        what="drones 1 and 4 flying",
    )
    assert [p for p in procs.procs if not p.alive()] == []
    poses.close()
    truths.close()
