"""The UDP edge against plain sockets on private loopback addresses; the state frame builder."""

from __future__ import annotations

import socket
import time

import pytest

from common.addressing import REAL_TELLO_IP, nth_address
from common.models import StateFrame
from services.driver.config import DriverConfig, DroneAddress
from services.driver.link import DroneLink, LinkError
from tests.support import private_loopback_base, state_text, wait_until


def _udp(ip: str, port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((ip, port))
    s.settimeout(2.0)
    return s


def test_link_talks_only_to_its_drone() -> None:
    drone_ip, local_ip = private_loopback_base(), private_loopback_base()
    drone = _udp(drone_ip)
    drone_port = drone.getsockname()[1]
    stranger = _udp(nth_address(drone_ip, 50))
    link = DroneLink("1", DroneAddress(drone_ip, drone_port, local_ip, _free_udp_port(local_ip)))
    try:
        link.send("command")
        data, source = drone.recvfrom(100)
        assert data == b"command" and source[0] == local_ip
        drone.sendto(b"ok", source)
        stranger.sendto(b"ok", source)
        replies = wait_until(lambda: link.replies(), 2.0, what="reply")
        assert replies == ["ok"]
        time.sleep(0.1)
        assert link.replies() == []
        assert link.foreign == 1

        state_addr = link.state_sock.getsockname()
        other_port = _udp(drone_ip)  # the drone may send state from another of its ports
        other_port.sendto(state_text(60), state_addr)
        stranger.sendto(state_text(11), state_addr)
        states = wait_until(lambda: link.states(), 2.0, what="state")
        time.sleep(0.1)
        states += link.states()
        assert states == [state_text(60)]
        assert link.foreign == 2
        other_port.close()
    finally:
        link.close()
        drone.close()
        stranger.close()


def test_a_taken_state_port_is_a_clear_error() -> None:
    local_ip = private_loopback_base()
    taken = _udp(local_ip)
    try:
        with pytest.raises(LinkError, match="cannot bind the state socket"):
            DroneLink("1", DroneAddress("127.0.1.1", 8889, local_ip, taken.getsockname()[1]))
    finally:
        taken.close()


def test_default_addresses_follow_the_scheme_and_stay_on_loopback() -> None:
    cfg = DriverConfig()
    addrs = cfg.addresses(["1", "2"])
    assert (addrs["2"].drone_ip, addrs["2"].local_ip) == ("127.0.1.2", "127.0.2.2")
    with pytest.raises(ValueError, match="not a loopback address"):
        DriverConfig(drone_ip=REAL_TELLO_IP).addresses(["1"])
    assert DriverConfig(real=True).addresses(["1"])["1"].local_ip == "0.0.0.0"
    with pytest.raises(ValueError, match="one --local-ip per drone"):
        DriverConfig(real=True).addresses(["1", "2"])


def test_state_frame_clamps_and_lists_out_of_range_fields() -> None:
    frame = StateFrame.from_datagram("1", 7, 123.0, state_text(60).replace(b"templ:60", b"templ:900"))
    assert frame.out_of_range == ("templ",)
    assert frame.templ == 150 and frame.bat == 60 and frame.seq == 7 and frame.recv_time == 123.0


def _free_udp_port(ip: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((ip, 0))
        return s.getsockname()[1]
