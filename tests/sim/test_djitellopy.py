"""Unmodified djitellopy flies the sim: connect, battery, takeoff, forward 50, cw 90, rc, land, end.

djitellopy binds the wildcard address on 8889 and 8890 and can talk only to
port 8889, so this test alone uses the default drone address 127.0.1.1:8889;
djitellopy's wildcard binds are redirected to 127.0.0.1 for its module only.
"""

from __future__ import annotations

import socket
import time
import types

import pytest

from common import addressing
from tests.sim.helpers import RunningSim, udp_port_free

djitellopy_tello = pytest.importorskip("djitellopy.tello")

SIM_IP = addressing.SIM_BASE_IP
PORTS = [(SIM_IP, 8889), ("127.0.0.1", 8889), ("127.0.0.1", 8890)]


class _LoopbackSocket(socket.socket):
    """socket.socket whose wildcard binds go to 127.0.0.1; remembers itself so the test can close it."""

    made: list["_LoopbackSocket"] = []

    def __init__(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        _LoopbackSocket.made.append(self)

    def bind(self, address):  # type: ignore[no-untyped-def]
        host, port = address
        super().bind(("127.0.0.1" if host in ("", "0.0.0.0") else host, port))


@pytest.fixture
def djitellopy_on_loopback(monkeypatch):
    busy = [f"{ip}:{port}" for ip, port in PORTS if not udp_port_free(ip, port)]
    if busy:
        pytest.skip(f"djitellopy needs {', '.join(busy)} (in use, e.g. by a running deploy/run_all.sh)")
    shim = types.SimpleNamespace(socket=_LoopbackSocket, AF_INET=socket.AF_INET, SOCK_DGRAM=socket.SOCK_DGRAM)
    monkeypatch.setattr(djitellopy_tello, "socket", shim)
    monkeypatch.setattr(djitellopy_tello, "threads_initialized", False)
    monkeypatch.setattr(djitellopy_tello, "drones", {})
    try:
        yield djitellopy_tello.Tello
    finally:
        for sock in _LoopbackSocket.made:
            try:
                sock.shutdown(socket.SHUT_RDWR)  # wakes djitellopy's receiver threads, which then exit
            except OSError:
                pass
            sock.close()
        _LoopbackSocket.made.clear()


@pytest.mark.timeout(45)
def test_djitellopy_flies_the_sim(djitellopy_on_loopback):
    Tello = djitellopy_on_loopback
    sim = RunningSim(["1"], SIM_IP, 8889, 8890)
    try:
        tello = Tello(host=SIM_IP)
        tello.connect()
        assert tello.get_battery() == 100
        tello.takeoff()
        assert sim.edge.last("1").z == pytest.approx(0.8, abs=0.05)
        tello.move_forward(50)
        after_forward = sim.edge.last("1")
        assert after_forward.x == pytest.approx(0.5, abs=0.05)
        assert after_forward.y == pytest.approx(0.0, abs=0.05)
        tello.rotate_clockwise(90)
        assert sim.edge.last("1").yaw == pytest.approx(-90.0, abs=3.0)
        tello.send_rc_control(0, 50, 0, 0)  # forward, which is now world -y
        time.sleep(1.0)
        tello.send_rc_control(0, 0, 0, 0)
        time.sleep(0.5)
        after_rc = sim.edge.last("1")
        assert after_rc.y < -0.2 and after_rc.x == pytest.approx(0.5, abs=0.05)
        assert tello.get_height() == 80 and tello.get_yaw() == 90
        tello.land()
        assert not sim.edge.last("1").flying and sim.edge.last("1").z == 0.0
        tello.end()
    finally:
        sim.close()
