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
from common.models import SimTruth
from tests.sim.helpers import RunningSim
from tests.support import udp_port_free, wait_until

djitellopy_tello = pytest.importorskip("djitellopy.tello")

SIM_IP = addressing.SIM_BASE_IP
PORTS = [(SIM_IP, 8889), ("127.0.0.1", 8889), ("127.0.0.1", 8890)]


class _LoopbackSocket(socket.socket):
    """socket.socket whose wildcard binds go to 127.0.0.1; remembers itself so the test can close it."""

    made: list[_LoopbackSocket] = []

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
        # Its receiver threads log an error when their socket goes away; that is the intended exit.
        monkeypatch.setattr(djitellopy_tello.Tello.LOGGER, "disabled", True)
        for sock in _LoopbackSocket.made:
            try:
                sock.shutdown(socket.SHUT_RDWR)  # wakes djitellopy's receiver threads, which then exit
            except OSError:
                pass
            sock.close()
        _LoopbackSocket.made.clear()
        time.sleep(0.2)


@pytest.mark.timeout(45)
def test_djitellopy_flies_the_sim(djitellopy_on_loopback):
    Tello = djitellopy_on_loopback
    sim = RunningSim(["1"], SIM_IP, 8889, 8890)

    def truth_soon(predicate, what: str) -> SimTruth:  # type: ignore[no-untyped-def]
        """Truth is published at 10 Hz: the sample after an `ok` may still be on its way."""
        return wait_until(lambda: predicate(sim.edge.last("1")) and sim.edge.last("1"), 1.0, what=what)

    try:
        tello = Tello(host=SIM_IP)
        tello.connect()
        assert tello.get_battery() == 100
        tello.takeoff()
        truth_soon(lambda t: t.z == pytest.approx(0.8, abs=0.02), "take-off to 0.8 m")
        tello.move_forward(50)
        truth_soon(lambda t: (t.x, t.y) == pytest.approx((0.5, 0.0), abs=0.02), "forward 50 -> x 0.5")
        tello.rotate_clockwise(90)
        truth_soon(lambda t: t.yaw == pytest.approx(-90.0, abs=1.0), "cw 90 -> yaw -90")
        tello.send_rc_control(0, 50, 0, 0)  # forward, which is now world -y
        time.sleep(1.0)
        tello.send_rc_control(0, 0, 0, 0)
        after_rc = truth_soon(lambda t: t.vy == pytest.approx(0.0, abs=0.01), "hover after rc")
        assert after_rc.y < -0.2 and after_rc.x == pytest.approx(0.5, abs=0.02)
        assert tello.get_height() == 80 and tello.get_yaw() == 90
        tello.land()
        truth_soon(lambda t: not t.flying and t.z == 0.0, "landed")
        tello.end()
    finally:
        sim.close()
