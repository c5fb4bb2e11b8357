"""Drones behind their own interfaces: the address config, the refusals at start, the wrong-interface rule."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
from pathlib import Path

import pytest

from common.addressing import REAL_TELLO_IP
from common.config import ConfigError, load_section
from services.driver.config import DriverConfig
from services.driver.ifwatch import Bound, charged
from tests.support import ROOT, run_module

pytestmark = pytest.mark.timeout(60)


def _two_interfaces() -> list[str]:
    names = [name for _, name in socket.if_nameindex()]
    if len(names) < 2:
        pytest.skip("this machine has fewer than two network interfaces")
    return names[:2]


def test_a_real_fleet_is_every_drone_at_the_tello_address_each_on_its_own_interface() -> None:
    names = _two_interfaces()
    addrs = DriverConfig(real=True, interface=names).addresses(["1", "2"])
    assert [(a.drone_ip, a.local_ip, a.interface) for a in addrs.values()] == [
        (REAL_TELLO_IP, "0.0.0.0", names[0]),
        (REAL_TELLO_IP, "0.0.0.0", names[1]),
    ]


def test_simulated_drones_behind_interfaces_share_one_loopback_address() -> None:
    names = _two_interfaces()
    addrs = DriverConfig(interface=names, drone_ip="127.77.0.1", local_ip=["127.78.0.1"]).addresses(
        ["1", "2"]
    )
    assert {(a.drone_ip, a.local_ip) for a in addrs.values()} == {("127.77.0.1", "127.78.0.1")}
    with pytest.raises(ConfigError, match="not a loopback address"):
        DriverConfig(interface=names, drone_ip=REAL_TELLO_IP).addresses(["1", "2"])


def test_one_interface_in_the_config_file_is_a_plain_string(tmp_path: Path) -> None:
    path = tmp_path / "tello.toml"
    path.write_text('[driver]\nreal = true\ninterface = "lo"\n')
    cfg = load_section(DriverConfig, path, "driver")
    assert cfg.addresses(["1"])["1"].interface == "lo"


@pytest.mark.parametrize(
    ("names", "ids", "message"),
    [
        (["nosuch0"], ["1"], "no network interface 'nosuch0'"),
        (["lo", "lo"], ["1", "2"], "interface 'lo' is given twice"),
        (["lo"], ["1", "2"], "1 name(s) for 2 drone(s)"),
    ],
)
def test_interfaces_it_cannot_use_are_refused_by_name(names: list[str], ids: list[str], message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        DriverConfig(real=True, interface=names).addresses(ids)
    assert message in str(exc.value)


def test_the_driver_refuses_a_missing_interface_at_start_in_one_line() -> None:
    out = run_module("services.driver", "--real", "--id", "1", "2", "--interface", "lo", "nosuch0")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: --interface: no network interface 'nosuch0' on this machine (see `ip link`)"
    ]


def test_without_cap_net_raw_the_driver_says_what_it_needs() -> None:
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv, to run the driver as an unprivileged user")
    unprivileged = ["setpriv", "--reuid", "65534", "--regid", "65534", "--clear-groups", "--inh-caps=-all"]
    readable = subprocess.run(
        [*unprivileged, "test", "-r", str(ROOT / "services" / "driver" / "__main__.py")]
    )
    if readable.returncode != 0:
        pytest.skip(f"user nobody cannot read {ROOT} (a checkout under a private directory)")
    out = run_module(
        "services.driver", "--id", "1", "--interface", "lo", prefix=unprivileged, env={"HOME": "/tmp"}
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and "needs root or CAP_NET_RAW" in lines[-1], out.stderr


def test_a_datagram_is_charged_to_the_drones_whose_ports_it_missed_not_to_the_one_it_reached() -> None:
    bound = [
        Bound("1", 11, "127.77.0.2", 40001),
        Bound("1", 11, "127.77.0.2", 8890),
        Bound("2", 12, "127.77.0.2", 40002),
        Bound("2", 12, "127.77.0.2", 8890),
        Bound("3", 13, "0.0.0.0", 8890),
    ]
    assert charged(bound, 11, "127.77.0.2", 8890) == []  # drone 1's state on its own adapter
    assert charged(bound, 12, "127.77.0.2", 40001) == ["1"]  # on drone 2's adapter, at drone 1's port
    assert charged(bound, 99, "127.77.0.2", 8890) == ["1", "2", "3"]  # from a stranger's network
    assert charged(bound, 12, "127.77.0.9", 8890) == ["3"]  # only the wildcard takes that address
    assert charged(bound, 11, "127.77.0.2", 5000) == []  # no drone's port
