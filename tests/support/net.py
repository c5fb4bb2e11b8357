"""Free ports and private loopback addresses, so that concurrent tests never share a socket."""

from __future__ import annotations

import random
import socket

from tests.support.wait import wait_until


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def udp_port_free(ip: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((ip, port))
        except OSError:
            return False
    return True


def private_loopback_base() -> str:
    """A random 127.X.Y.1 base address, so that concurrent tests never share a UDP address."""
    return f"127.{random.randint(100, 250)}.{random.randint(0, 255)}.1"


def wait_for_port(port: int, timeout: float) -> None:
    def accepts() -> bool:
        with socket.socket() as s:
            s.settimeout(0.2)
            return s.connect_ex(("127.0.0.1", port)) == 0

    wait_until(accepts, timeout, interval=0.05, what=f"tcp port {port}")
