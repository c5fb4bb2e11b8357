"""Datagrams for a drone that came in on another interface: dropped by the kernel, counted here.

A drone's sockets are bound to its interface (SO_BINDTODEVICE), so the kernel
never hands them a datagram that arrived elsewhere: a reply spoofed on drone
2's Wi-Fi and aimed at drone 1's command port is dropped before the driver
could read it. To count such datagrams all the same, one raw UDP socket gets a
copy of every UDP datagram the machine receives for the drones' ports (a BPF
filter passes only those ports), with the interface it came in on
(IP_PKTINFO). A datagram is charged to each drone that has a socket at its
destination address and port but another interface, unless a drone on the
interface it did come in on has a socket there too (then it is that drone's).
A raw socket needs root or CAP_NET_RAW.
"""

from __future__ import annotations

import ctypes
import errno
import ipaddress
import logging
import socket
import struct
from dataclasses import dataclass

log = logging.getLogger(__name__)

IP_PKTINFO = 8  # <linux/in.h>; not exported by Python's socket module
SO_ATTACH_FILTER = 26  # <asm-generic/socket.h>
_PKTINFO = struct.Struct("i4s4s")  # struct in_pktinfo: ifindex, spec_dst, addr
_WILDCARD = "0.0.0.0"


class WatchError(OSError):
    """The raw socket cannot be opened (not root, no CAP_NET_RAW)."""


@dataclass(frozen=True)
class Bound:
    """One socket of a drone: the interface, address and port the kernel delivers it."""

    drone_id: str
    ifindex: int
    ip: str  # "0.0.0.0" takes any address on its interface
    port: int

    def takes(self, ip: str, port: int) -> bool:
        return port == self.port and self.ip in (_WILDCARD, ip)


class WrongInterfaceWatch:
    def __init__(self, bound: list[Bound]):
        self.bound = bound
        self.counts: dict[str, int] = {b.drone_id: 0 for b in bound}
        try:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_UDP)
        except OSError as exc:
            hint = " (needs root or CAP_NET_RAW)" if exc.errno == errno.EPERM else ""
            raise WatchError(
                f"cannot open the raw socket that counts wrong-interface datagrams: {exc.strerror}{hint}"
            ) from None
        try:
            self.sock.setsockopt(socket.IPPROTO_IP, IP_PKTINFO, 1)
            _attach_port_filter(self.sock, sorted({b.port for b in bound}))
            self.sock.setblocking(False)
        except OSError:
            self.sock.close()
            raise

    def drain(self) -> None:
        """Read every pending copy and charge the ones that came in on the wrong interface."""
        while True:
            try:
                data, ancdata, _, _ = self.sock.recvmsg(64, socket.CMSG_SPACE(_PKTINFO.size))
            except OSError:  # nothing pending, or an error reported on the socket: next wake
                return
            ifindex = _ifindex(ancdata)
            parsed = _udp_destination(data)
            if ifindex is None or parsed is None:
                continue
            dst, port = parsed
            for drone_id in charged(self.bound, ifindex, dst, port):
                self.counts[drone_id] += 1
                n = self.counts[drone_id]
                if n == 1 or n % 100 == 0:
                    log.warning(
                        "drone %s: dropped a datagram for %s:%d that came in on %s, not the drone's interface"
                        " (%d so far)",
                        drone_id,
                        dst,
                        port,
                        _ifname(ifindex),
                        n,
                    )

    def close(self) -> None:
        self.sock.close()


def charged(bound: list[Bound], ifindex: int, dst: str, port: int) -> list[str]:
    """The drones a datagram that came in on `ifindex` for dst:port missed (sorted ids)."""
    takers = [b for b in bound if b.takes(dst, port)]
    if any(b.ifindex == ifindex for b in takers):
        return []  # delivered to the drone on that interface: its own
    return sorted({b.drone_id for b in takers})


def _ifindex(ancdata: list[tuple[int, int, bytes]]) -> int | None:
    for level, kind, data in ancdata:
        if level == socket.IPPROTO_IP and kind == IP_PKTINFO and len(data) >= _PKTINFO.size:
            return int(_PKTINFO.unpack_from(data)[0])
    return None


def _udp_destination(packet: bytes) -> tuple[str, int] | None:
    """Destination address and port of an IPv4 packet carrying UDP (a raw socket's view)."""
    if len(packet) < 20:
        return None
    ihl = (packet[0] & 0x0F) * 4
    if len(packet) < ihl + 4:
        return None
    return str(ipaddress.IPv4Address(packet[16:20])), struct.unpack_from("!H", packet, ihl + 2)[0]


def _ifname(ifindex: int) -> str:
    try:
        return socket.if_indextoname(ifindex)
    except OSError:
        return f"interface #{ifindex}"


def _attach_port_filter(sock: socket.socket, ports: list[int]) -> None:
    """A classic BPF program: pass UDP datagrams whose destination port is one of `ports`.

    Without it the raw socket would wake the driver for every UDP datagram of
    the machine (video streams included). The kernel copies the program.
    """
    ldx_iphdr_len = (0xB1, 0, 0, 0)  # X = 4 * (packet[0] & 0xf)
    ld_dst_port = (0x48, 0, 0, 2)  # A = ntohs(packet[X + 2])
    n = len(ports)
    jumps = [(0x15, n - k, 0, port) for k, port in enumerate(ports)]  # A == port: to "pass"
    program = [ldx_iphdr_len, ld_dst_port, *jumps, (0x06, 0, 0, 0), (0x06, 0, 0, 0xFFFF)]
    code = b"".join(struct.pack("HBBI", *insn) for insn in program)
    buf = ctypes.create_string_buffer(code, len(code))
    sock.setsockopt(
        socket.SOL_SOCKET, SO_ATTACH_FILTER, struct.pack("HL", len(program), ctypes.addressof(buf))
    )
