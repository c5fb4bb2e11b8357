"""Station-mode fleets: Tello EDUs at their own addresses on one network, all on 8889 with state to 8890."""

from __future__ import annotations

import pytest
import zenoh

from common.config import ConfigError
from deploy.run_all import parse_args
from services.driver.config import DriverConfig, StationDrone
from tests.support import Processes, Stack, private_loopback_base, wait_until


def scattered(base: str, *hosts: int) -> list[str]:
    """Addresses of one /24 that follow no scheme, as a DHCP server hands them out."""
    prefix = base.rsplit(".", 1)[0]
    return [f"{prefix}.{h}" for h in hosts]


def test_each_listed_drone_is_reached_at_its_own_address_on_the_tello_ports():
    ips = scattered("127.30.1.1", 17, 4, 201)
    cfg = DriverConfig(drones=[StationDrone(id=i, address=ip) for i, ip in zip(["a", "b", "c"], ips)])
    addrs = cfg.addresses(["a", "b", "c"])
    assert [(a.drone_ip, a.drone_port, a.state_port) for a in addrs.values()] == [
        (ip, 8889, 8890) for ip in ips
    ]
    assert len({a.local_ip for a in addrs.values()}) == 3  # a local address each: state comes to 8890 of each


def test_drone_ip_with_one_address_per_id_is_station_mode_too():
    ips = scattered("127.30.1.1", 9, 3)
    addrs = DriverConfig(drone_ip=ips, local_ip=["127.31.0.1"]).addresses(["1", "2"])
    assert [a.drone_ip for a in addrs.values()] == ips
    assert [a.local_ip for a in addrs.values()] == ["127.31.0.1", "127.31.0.2"]


@pytest.mark.parametrize(
    "cfg,ids,why",
    [
        (DriverConfig(drone_ip=["127.30.1.5", "127.30.1.5"]), ["1", "2"], "share the address 127.30.1.5"),
        (
            DriverConfig(
                drones=[
                    StationDrone(id="1", address="127.30.1.5"),
                    StationDrone(id="2", address="127.30.1.5"),
                ]
            ),
            ["1", "2"],
            "share the address",
        ),
        (DriverConfig(drone_ip=["127.30.1.5", "127.30.1.6"]), ["1", "2", "3"], "give one per drone"),
        (DriverConfig(drones=[StationDrone(id="1", address="127.30.1.5")]), ["1", "2"], "2 have no"),
        (
            DriverConfig(drone_ip=["127.30.1.5", "127.30.1.6"], local_ip=["127.31.0.1", "127.31.0.1"]),
            ["1", "2"],
            "both receive state on 127.31.0.1:8890",
        ),
        (
            DriverConfig(real=True, drone_ip=["192.168.1.20", "192.168.1.21"]),
            ["1", "2"],
            "both receive state on 0.0.0.0:8890",
        ),
        (DriverConfig(drone_ip=["192.168.1.20", "192.168.1.21"]), ["1", "2"], "not a loopback address"),
    ],
)
def test_shared_addresses_and_ports_used_twice_are_refused_with_a_message(cfg, ids, why):
    with pytest.raises(ConfigError, match=why):
        cfg.addresses(ids)


def test_run_all_takes_the_list_and_refuses_an_address_twice(capsys):
    opts = parse_args(["--real", "--drone-ip", "192.168.1.20", "192.168.1.21"])
    assert (opts.drones, opts.drone_ips) == (2, ["192.168.1.20", "192.168.1.21"])
    with pytest.raises(SystemExit):
        parse_args(["--real", "--drone-ip", "192.168.1.20", "192.168.1.20"])
    assert "given twice" in capsys.readouterr().err


@pytest.mark.timeout(90)
def test_a_station_mode_fleet_of_three_drones_is_flown_by_one_driver(
    procs: Processes, router: str, zsession: zenoh.Session
) -> None:
    ids = ["1", "2", "3"]
    where = scattered(private_loopback_base(), 23, 7, 142)
    stack = Stack.start(procs, router, ids=ids, session=zsession, drone_ips=where)
    stack.start_sim()
    stack.start_driver()
    for i in ids:
        stack.put("takeoff", i)
    for i in ids:
        probe = stack.probe(i)
        wait_until(lambda: probe.last_truth().flying and probe.last_truth().z > 0.7, 15.0, what=f"{i} up")
    stack.put("forward 50", "2")  # one drone of the fleet moves, the others hover
    wait_until(lambda: stack.probe("2").last_truth().x > 0.45, 15.0, what="drone 2 forward")
    assert all(abs(stack.probe(i).last_truth().x) < 0.05 for i in ("1", "3"))
    for i in ids:
        stack.put("land", i)
    for i in ids:
        stack.wait_landed(i, timeout=15.0)
