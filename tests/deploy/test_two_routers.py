"""Many machines on one: router A near the drone (sim + driver), router B elsewhere (twin + a client).

A command put on B flies the drone on A; `get tello/1/twin/pose` on A is answered by
the twin on B; after router B is killed and restarted, everything on B reconnects by
itself and the flow resumes. Two variants: two routers on loopback ports of this
host, and (where `ip netns` is permitted) two network namespaces joined by a veth
pair, so that A and B are separate hosts with separate loopbacks.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field

import pytest

from common.models import Pose, SimTruth
from deploy.wiring import Layout, service_argv
from tests.support import ROOT, Proc, Processes, free_tcp_port, private_loopback_base, wait_until
from tests.support.netns import inside, ip, made_namespaces

pytestmark = [
    pytest.mark.timeout(120),
    pytest.mark.skipif(
        not all((ROOT / "services" / s / "__main__.py").is_file() for s in ("sim", "driver", "twin")),
        reason="needs services/sim, services/driver and services/twin",
    ),
]


@dataclass
class Side:
    """One "machine": a network namespace (or none: this host) and its router's endpoint."""

    netns: str | None
    listen: str
    extra_addresses: list[str] = field(default_factory=list)

    def argv(self, *args: str) -> list[str]:
        return [*inside(self.netns), sys.executable, *args]


@dataclass
class Topology:
    procs: Processes
    a: Side
    b: Side
    connect_b_to_a: str  # the endpoint of router A as seen from B

    def start(self, side: Side, name: str, *args: str) -> Proc:
        return self.procs.start(name, *args, prefix=inside(side.netns))

    def router(self, side: Side, name: str, config: str, *extra: str) -> Proc:
        return self.start(
            side, name, "-m", "deploy.router", "--config", config, "--listen", side.listen, *extra
        )

    def router_a(self) -> Proc:
        return self.router(self.a, "router-a", "deploy/router.json5")

    def router_b(self) -> Proc:
        return self.router(self.b, "router-b", "deploy/site-router.json5", "--connect", self.connect_b_to_a)

    def cli(self, side: Side, *args: str, timeout: float = 20.0) -> list[dict[str, object]]:
        out = subprocess.run(
            side.argv("-m", "common.client", "--zenoh", side.listen, *args),
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )
        return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def truth(topo: Topology) -> SimTruth | None:
    lines = topo.cli(topo.a, "watch", "tello/1/sim/truth", "--count", "1", "--duration", "3")
    return SimTruth.model_validate(lines[0]["value"]) if lines else None


def pose_from_a(topo: Topology) -> Pose | None:
    lines = topo.cli(topo.a, "get", "tello/1/twin/pose", "--timeout", "2")
    return Pose.model_validate(lines[0]["value"]) if lines else None


def fly_across(topo: Topology) -> None:
    sim_ip, local_ip = private_loopback_base(), private_loopback_base()
    for side, addr in ((topo.a, sim_ip), (topo.a, local_ip)):
        if side.netns:
            subprocess.run(["ip", "-n", side.netns, "addr", "add", f"{addr}/32", "dev", "lo"], check=True)
    topo.router_a()
    layout = Layout(ids=["1"], sim_ip=sim_ip, local_ip=local_ip)
    topo.start(topo.a, "sim", *service_argv("sim", layout, topo.a.listen)[1:], "--no-noise")
    topo.start(topo.a, "driver", *service_argv("driver", layout, topo.a.listen)[1:])
    router_b = topo.router_b()
    topo.start(topo.b, "twin", *service_argv("twin", layout, topo.b.listen)[1:])

    # The twin on B answers a query made on A once state flows A -> B.
    wait_until(lambda: pose_from_a(topo), 45.0, interval=0.5, what="pose from the twin on B, asked on A")
    # A command put on B flies the drone on A.
    wait_until(
        lambda: (
            topo.cli(topo.b, "send", "1", "takeoff") is not None
            and (t := truth(topo)) is not None
            and t.flying
            and t.z > 0.5
        ),
        40.0,
        interval=1.0,
        what="the drone on A flying after takeoff put on B",
    )
    wait_until(
        lambda: (p := pose_from_a(topo)) is not None and p.z > 0.5,
        20.0,
        interval=0.5,
        what="the twin on B seeing the drone fly",
    )

    # Router B dies and comes back on the same port: B's twin and clients reconnect by themselves.
    router_b.signal(9)
    router_b.popen.wait(5)
    topo.router_b()
    wait_until(lambda: pose_from_a(topo), 30.0, interval=0.5, what="pose from B after router B restarted")

    def turned() -> bool:
        return (t := truth(topo)) is not None and t.yaw < -60

    # Sent again only while the drone has not turned: a second cw 90 would carry it past -60 degrees.
    wait_until(
        lambda: turned() or (topo.cli(topo.b, "send", "1", "cw", "90") is not None and turned()),
        40.0,
        interval=1.5,
        what="cw 90 put on B turning the drone on A after the restart",
    )
    wait_until(
        lambda: (p := pose_from_a(topo)) is not None and p.yaw < -60,
        20.0,
        interval=0.5,
        what="the twin on B following the turn after the restart",
    )
    topo.cli(topo.b, "send", "1", "land")


def test_two_routers_on_loopback_ports(procs: Processes):
    pa, pb = free_tcp_port(), free_tcp_port()
    a = Side(None, f"tcp/127.0.0.1:{pa}")
    b = Side(None, f"tcp/127.0.0.1:{pb}")
    fly_across(Topology(procs, a, b, a.listen))


@pytest.fixture
def namespaces(procs: Processes) -> Iterator[tuple[str, str]]:
    """Two namespaces joined by a veth pair: A has 127.0.0.2, B has 127.0.0.1, each reaching the other."""
    tag = f"{os.getpid() % 10000}{random.randint(0, 999)}"
    ns_a, ns_b, veth_a, veth_b = f"ttA{tag}", f"ttB{tag}", f"tva{tag}", f"tvb{tag}"
    with made_namespaces(procs, ns_a, ns_b):
        ip("link", "add", veth_a, "type", "veth", "peer", "name", veth_b)
        ip("link", "set", veth_a, "netns", ns_a)
        ip("link", "set", veth_b, "netns", ns_b)
        for ns, veth, mine, other in (
            (ns_a, veth_a, "127.0.0.2", "127.0.0.1"),
            (ns_b, veth_b, "127.0.0.1", "127.0.0.2"),
        ):
            ip("-n", ns, "link", "set", "lo", "up")
            # Only this side's own addresses are local: the other side's 127.x lies across the veth.
            if mine == "127.0.0.1":
                ip("-n", ns, "route", "del", "local", "127.0.0.0/8", "dev", "lo", "table", "local")
            else:
                ip("-n", ns, "addr", "del", "127.0.0.1/8", "dev", "lo")
                ip("-n", ns, "addr", "add", f"{mine}/32", "dev", "lo")
            ip("-n", ns, "link", "set", veth, "up")
            ip("-n", ns, "route", "add", f"{other}/32", "dev", veth, "src", mine)
            for conf in ("all", veth, "lo"):
                ip("netns", "exec", ns, "sysctl", "-q", "-w", f"net.ipv4.conf.{conf}.route_localnet=1")
                ip("netns", "exec", ns, "sysctl", "-q", "-w", f"net.ipv4.conf.{conf}.rp_filter=0")
        yield ns_a, ns_b


def test_two_routers_in_two_network_namespaces(procs: Processes, namespaces: tuple[str, str]):
    ns_a, ns_b = namespaces
    pa, pb = free_tcp_port(), free_tcp_port()
    a = Side(ns_a, f"tcp/127.0.0.2:{pa}")
    b = Side(ns_b, f"tcp/127.0.0.1:{pb}")
    # From B, A's address lies across the veth (not on B's own loopback), and the other way round.
    for ns, other in ((ns_b, "127.0.0.2"), (ns_a, "127.0.0.1")):
        route = subprocess.run(["ip", "-n", ns, "route", "get", other], capture_output=True, text=True).stdout
        assert "dev tv" in route and not route.startswith("local"), route
    fly_across(Topology(procs, a, b, a.listen))
