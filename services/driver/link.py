"""UDP to one drone: send commands, receive its replies and its state datagrams.

Both sockets bind one specific local address (never the wildcard, except for
one real drone without --local-ip, or real drones each on its own interface
without --local-ip), because Tello clients tell drones apart
by address. Only datagrams from the configured drone address are accepted;
anything else is counted and dropped, so that a spoofed state datagram from
another address never becomes published state.

With an interface (plain Tellos in a fleet, all at 192.168.10.1) both sockets
are also bound to that device (SO_BINDTODEVICE): they send out of it whatever
the routing table says, and the kernel gives them only datagrams that came in
on it, so drones that share an address never see each other's datagrams.
"""

from __future__ import annotations

import errno
import logging
import socket

from services.driver.config import DroneAddress

log = logging.getLogger(__name__)

MAX_DATAGRAM = 2048


class LinkError(OSError):
    """A socket the driver cannot open (address in use, address not on this machine)."""


class DroneLink:
    def __init__(self, drone_id: str, addr: DroneAddress):
        self.drone_id = drone_id
        self.addr = addr
        self.target = (addr.drone_ip, addr.drone_port)
        self.foreign = 0  # datagrams from anyone but the drone
        self.send_errors = 0
        self.cmd_sock = bind_udp(drone_id, addr.local_ip, 0, "command", addr.interface)
        try:
            self.state_sock = bind_udp(drone_id, addr.local_ip, addr.state_port, "state", addr.interface)
        except LinkError:
            self.cmd_sock.close()
            raise

    @property
    def cmd_port(self) -> int:
        """The local port replies come back to (chosen by the kernel)."""
        return int(self.cmd_sock.getsockname()[1])

    def send(self, text: str) -> None:
        try:
            self.cmd_sock.sendto(text.encode("ascii"), self.target)
        except OSError as exc:
            self.send_errors += 1
            warn_rarely(
                log,
                self.send_errors,
                "drone %s: cannot send to %s:%d: %s (%d errors)",
                self.drone_id,
                *self.target,
                exc.strerror,
                self.send_errors,
            )

    def replies(self) -> list[str]:
        """The next reply from the drone's command port (one per call; the I/O thread calls on readiness)."""
        out: list[str] = []
        for data, source in _receive(self.cmd_sock):
            if source != self.target:
                self._foreign(source, "reply")
                continue
            out.append(data.decode("ascii", errors="replace"))
        return out

    def states(self) -> list[bytes]:
        """The next state datagram sent by the drone's address (from any of its ports; one per call)."""
        out: list[bytes] = []
        for data, source in _receive(self.state_sock):
            if source[0] != self.addr.drone_ip:
                self._foreign(source, "state")
                continue
            out.append(data)
        return out

    def _foreign(self, source: tuple[str, int], what: str) -> None:
        self.foreign += 1
        warn_foreign(log, self.drone_id, what, source, self.foreign)

    def close(self) -> None:
        self.cmd_sock.close()
        self.state_sock.close()


def warn_rarely(logger: logging.Logger, count: int, message: str, *args: object) -> None:
    """The `count`th time of a problem that repeats: logged the first time, then every 100th."""
    if count == 1 or count % 100 == 0:
        logger.warning(message, *args)


def warn_foreign(
    logger: logging.Logger, drone_id: str, what: str, source: tuple[str, int], count: int
) -> None:
    """A datagram from anyone but the drone, dropped (the `count`th of the socket)."""
    warn_rarely(
        logger,
        count,
        "drone %s: dropped %s datagram from %s:%d, not the drone (%d so far)",
        drone_id,
        what,
        *source,
        count,
    )


def bind_udp(
    drone_id: str, ip: str, port: int, what: str, interface: str | None, recv_buffer: int | None = None
) -> socket.socket:
    """A non-blocking UDP socket of one drone on `ip:port` (and its `interface`); LinkError says why not."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if recv_buffer is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, recv_buffer)
    if interface is not None:
        try:
            # Before bind(): then two drones' sockets may share one address and port on two devices.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, interface.encode())
        except OSError as exc:
            sock.close()
            hint = (
                " (binding to a network interface needs root or CAP_NET_RAW:"
                " run as root, or `sudo setcap cap_net_raw+ep` on the Python binary)"
                if exc.errno == errno.EPERM
                else ""
            )
            raise LinkError(
                f"drone {drone_id}: cannot bind the {what} socket to interface {interface}: {exc.strerror}{hint}"
            ) from None
    try:
        sock.bind((ip, port))
    except OSError as exc:
        sock.close()
        hint = (
            " (another driver running? give this one other --local-ip)"
            if exc.errno == errno.EADDRINUSE
            else ""
        )
        where = f"{ip}:{port}" + (f" on {interface}" if interface else "")
        raise LinkError(
            f"drone {drone_id}: cannot bind the {what} socket to {where}: {exc.strerror}{hint}"
        ) from None
    sock.setblocking(False)
    return sock


def _receive(sock: socket.socket) -> list[tuple[bytes, tuple[str, int]]]:
    """At most one datagram: the selector is level-triggered, so another one pending wakes it again at
    once, and the read that would find the socket empty (an exception, a few us) is never paid."""
    try:
        data, source = sock.recvfrom(MAX_DATAGRAM)
    except OSError:  # nothing to read, or e.g. an ICMP error reported on the socket
        return []
    return [(data, source)]
