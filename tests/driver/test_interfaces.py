"""Plain Tellos in a fleet: two drones at one address, each behind its own interface, one driver.

The test builds its own two hosts as network namespaces: the drones' side
(one sim, both drones at 127.77.0.1, each bound to its own veth) and the
driver's side (router, driver, clients), joined by one veth pair per drone.
The driver's ends share one local address too, as adapters do that each got
their address from a Tello's DHCP. Only the device binding keeps the drones
apart. Needs root (namespaces, veth pairs, SO_BINDTODEVICE, a raw socket).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

from common.models import DriverStatus, StateFrame
from tests.support import ROOT, Proc, Processes, free_tcp_port, wait_until
from tests.support.netns import inside, ip, made_namespaces

pytestmark = pytest.mark.timeout(150)

DRONE_IP = "127.77.0.1"  # both drones
LOCAL_IP = "127.78.0.1"  # the driver's end of both veths


@dataclass(frozen=True)
class Fleet:
    """The two namespaces: `driver` (router, driver, clients) and `drones` (the sim)."""

    driver: str
    drones: str


def _sysctl(ns: str, key: str, value: str) -> None:
    ip("netns", "exec", ns, "sysctl", "-q", "-w", f"{key}={value}")


@pytest.fixture
def fleet(procs: Processes) -> Iterator[Fleet]:
    if os.geteuid() != 0:
        pytest.skip("needs root: makes network namespaces and veth pairs and binds sockets to them")
    tag = f"{os.getpid() % 100000}{random.randint(0, 9999)}"
    drv, drn = f"ttiD{tag}", f"ttiS{tag}"
    with made_namespaces(procs, drv, drn):
        for k in (1, 2):
            # Made inside the namespaces: the links never exist on this host, so their names cannot collide.
            ip(
                "link",
                "add",
                f"drv{k}",
                "netns",
                drv,
                "type",
                "veth",
                "peer",
                "name",
                f"drn{k}",
                "netns",
                drn,
            )
        for ns, prefix, mine, other in ((drv, "drv", LOCAL_IP, DRONE_IP), (drn, "drn", DRONE_IP, LOCAL_IP)):
            ip("-n", ns, "link", "set", "lo", "up")
            # 127.0.0.1 stays on lo (the router); the rest of 127/8 may lie across a veth.
            ip("-n", ns, "route", "del", "local", "127.0.0.0/8", "dev", "lo", "table", "local")
            for conf in ("all", "default", f"{prefix}1", f"{prefix}2"):
                _sysctl(ns, f"net.ipv4.conf.{conf}.route_localnet", "1")
                # Loose or off: the other side's one address is reachable over both veths.
                _sysctl(ns, f"net.ipv4.conf.{conf}.rp_filter", "0")
            for k in (1, 2):
                dev = f"{prefix}{k}"
                ip("-n", ns, "addr", "add", f"{mine}/32", "dev", dev)
                ip("-n", ns, "link", "set", dev, "up")
                ip("-n", ns, "route", "add", f"{other}/32", "dev", dev, "metric", str(k))
        yield Fleet(drv, drn)


def start_in(procs: Processes, ns: str, name: str, *args: str) -> Proc:
    return procs.start(name, *args, prefix=inside(ns))


class Client:
    """tello-cli run inside the driver's namespace."""

    def __init__(self, ns: str, endpoint: str):
        self.ns = ns
        self.endpoint = endpoint

    def run(self, *args: str) -> list[dict[str, object]]:
        out = subprocess.run(
            [
                "ip",
                "netns",
                "exec",
                self.ns,
                sys.executable,
                "-m",
                "common.client",
                "--zenoh",
                self.endpoint,
                *args,
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=30,
            stdin=subprocess.DEVNULL,
        )
        return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]

    def status(self) -> dict[str, DriverStatus]:
        lines = self.run("get", "tello/*/driver/status", "--timeout", "3")
        return {s.id: s for s in (DriverStatus.model_validate(line["value"]) for line in lines)}

    def heights(self) -> dict[str, int]:
        """The latest published height of each drone, cm, by the id it was published under."""
        lines = self.run("watch", "tello/*/state", "--count", "12", "--duration", "4")
        out: dict[str, int] = {}
        for line in lines:
            frame = StateFrame.model_validate(line["value"])
            assert line["key"] == f"tello/{frame.id}/state"
            out[frame.id] = frame.h
        return out


def test_two_drones_at_one_address_each_reached_only_over_its_own_interface(
    procs: Processes, fleet: Fleet
) -> None:
    port = free_tcp_port()  # a port of the driver's namespace, which has nothing else listening
    endpoint = f"tcp/127.0.0.1:{port}"
    start_in(
        procs,
        fleet.driver,
        "router",
        "-m",
        "deploy.router",
        "--config",
        "deploy/router.json5",
        "--listen",
        endpoint,
    )
    # The drones' namespace has no router: the sim's UDP side does not need one.
    start_in(
        procs,
        fleet.drones,
        "sim",
        "-m",
        "services.sim",
        "--id",
        "1",
        "2",
        "--ip",
        DRONE_IP,
        "--interface",
        "drn1",
        "drn2",
        "--no-noise",
        "--zenoh",
        endpoint,
    )
    driver = start_in(
        procs,
        fleet.driver,
        "driver",
        "-m",
        "services.driver",
        "--id",
        "1",
        "2",
        "--drone-ip",
        DRONE_IP,
        "--local-ip",
        LOCAL_IP,
        "--interface",
        "drv1",
        "drv2",
        "--zenoh",
        endpoint,
    )
    cli = Client(fleet.driver, endpoint)

    def both_linked() -> dict[str, DriverStatus] | None:
        s = cli.status()
        ok = set(s) == {"1", "2"} and all(x.link == "up" and x.state_age is not None for x in s.values())
        return s if ok else None

    status = wait_until(both_linked, 60.0, interval=1.0, what="both drones linked over their interfaces")
    assert {i: s.interface for i, s in status.items()} == {"1": "drv1", "2": "drv2"}

    # Each command reaches only its drone; each drone's state is published under its own id.
    cli.run("send", "1", "takeoff")
    wait_until(
        lambda: (h := cli.heights()).get("1", 0) > 50 and h.get("2") == 0,
        40.0,
        interval=0.5,
        what="drone 1 up and drone 2 still on the ground",
    )
    cli.run("send", "2", "takeoff")
    cli.run("send", "1", "land")
    wait_until(
        lambda: (h := cli.heights()).get("1") == 0 and h.get("2", 0) > 50,
        40.0,
        interval=0.5,
        what="drone 1 landed and drone 2 up",
    )

    # A reply spoofed from drone 2's network (its address, its interface) at drone 1's command port:
    # the kernel does not hand it to drone 1's socket; the driver counts it for drone 1.
    cmd_port = _command_port(driver, "1")
    spoofs = 3
    spoof = (
        "import socket\n"
        "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
        "s.setsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, b'drn2')\n"
        f"s.bind(({DRONE_IP!r}, 0))\n"
        f"for _ in range({spoofs}): s.sendto(b'ok', ({LOCAL_IP!r}, {cmd_port}))\n"
    )
    subprocess.run(["ip", "netns", "exec", fleet.drones, sys.executable, "-c", spoof], check=True, timeout=30)
    status = wait_until(
        lambda: (s := cli.status()) and s["1"].wrong_interface >= spoofs and s,
        20.0,
        interval=0.5,
        what="the spoofed datagrams counted for drone 1",
    )
    assert status["1"].wrong_interface == spoofs
    assert status["1"].foreign_datagrams == 0  # never read by drone 1's socket
    assert status["2"].wrong_interface == 0 and status["2"].foreign_datagrams == 0
    cli.run("send", "2", "land")


def _command_port(driver: Proc, drone_id: str) -> int:
    """Drone `drone_id`'s command port, from the driver's start-up line for it."""
    marker = "(command port "
    for line in driver.log().splitlines():
        if f"drone {drone_id}: " in line and marker in line:
            return int(line.split(marker, 1)[1].split(")", 1)[0])
    raise AssertionError(f"no command port logged for drone {drone_id}")
