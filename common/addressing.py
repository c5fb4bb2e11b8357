"""Default UDP addresses on one machine (docs/design.md, "World frame and conventions").

Simulated drone number n (1-based) lives at 127.0.1.n:8889; the driver talks
to it from 127.0.2.n and receives its state on 127.0.2.n:8890. Each drone
has its own address because Tello clients match replies and state by the
drone's source address.

Plain Tellos in a fleet are the exception: each is its own access point at
192.168.10.1, so the drones share one address and are told apart by the
network interface (one Wi-Fi adapter per drone) instead.
"""

from __future__ import annotations

import ipaddress
import socket

TELLO_CMD_PORT = 8889
TELLO_STATE_PORT = 8890
TELLO_VIDEO_PORT = 11111  # the drone sends its camera here after `streamon`
REAL_TELLO_IP = "192.168.10.1"  # used only behind --real
SIM_BASE_IP = "127.0.1.1"
DRIVER_BASE_IP = "127.0.2.1"


def nth_address(base: str, index: int) -> str:
    """The address `index` places after `base` (index 0 is `base`), skipping .0 and .255.

    Drone 254 after 127.0.1.1 is 127.0.2.1's neighbour range, so for large
    fleets callers pass bases far enough apart (the defaults allow 254 drones).
    """
    if index < 0:
        raise ValueError("index must be >= 0")
    addr = ipaddress.IPv4Address(base)
    host = int(addr) & 0xFF
    if not 1 <= host <= 254:
        raise ValueError(f"base address {base} must end in 1..254")
    slot = host - 1 + index
    net = (int(addr) & ~0xFF) + (slot // 254) * 256
    return str(ipaddress.IPv4Address(net + 1 + slot % 254))


def drone_numbers(ids: list[str]) -> dict[str, int]:
    """Map each id to its drone number n: a numeric id is its own number, others count in order."""
    if all(i.isdigit() and int(i) >= 1 for i in ids):
        return {i: int(i) for i in ids}
    return {i: k + 1 for k, i in enumerate(ids)}


def is_loopback(ip: str) -> bool:
    return ipaddress.ip_address(ip).is_loopback


def drone_address(base: str, number: int) -> str:
    """Address of drone number `number` (1-based) in the scheme that starts at `base`."""
    return nth_address(base, number - 1)


def check_interfaces(names: list[str]) -> None:
    """Each name an interface of this machine, none used twice; ValueError naming the one that is not."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ValueError(f"interface {name!r} is given twice: one interface per drone")
        seen.add(name)
        try:
            socket.if_nametoindex(name)
        except OSError:
            raise ValueError(f"no network interface {name!r} on this machine (see `ip link`)") from None
