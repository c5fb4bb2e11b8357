"""UDP 11111 of one drone: its camera datagrams in, access units out (services.driver.video).

The socket binds the driver's own local address for that drone, and its
network interface where it has one, as the command and state sockets do, so every drone of a fleet has its own video
port and two streams can never mix; datagrams from any address but the
drone's are counted and dropped. It is bound from the start: a drone sends
video only after `streamon`, and nothing is lost while the command is in
flight.
"""

from __future__ import annotations

import logging
import socket
import struct

from common.models import VideoHealth
from services.driver.config import DroneAddress
from services.driver.link import bind_udp, warn_foreign
from services.driver.video import AccessUnit, Reassembler, StreamHealth

log = logging.getLogger(__name__)

RECV_BUFFER = 1 << 20  # a 960x720 key frame is some 30 datagrams, sent at once
MAX_READS = 256  # per wake-up, so that a flood cannot starve the other drones
SO_TIMESTAMPNS = 35  # Linux <asm-generic/socket.h>; the socket module does not export it
_TIMESPEC = struct.Struct("qq")
_ANCILLARY = socket.CMSG_SPACE(_TIMESPEC.size)


def _kernel_stamp(ancdata: list[tuple[int, int, bytes]], fallback: float) -> float:
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack(data[: _TIMESPEC.size])
            return sec + nsec / 1e9
    return fallback


class VideoLink:
    def __init__(self, drone_id: str, addr: DroneAddress, port: int):
        self.drone_id = drone_id
        self.drone_ip = addr.drone_ip
        self.reassembler = Reassembler()
        self.health = StreamHealth()
        self.seq = 0
        self.foreign = 0
        self.heard = False
        self.sock = bind_udp(drone_id, addr.local_ip, port, "video", addr.interface, RECV_BUFFER)
        # The kernel stamps each datagram as it lands, so a frame's receive time does not include the
        # time it waited for the driver to wake, and the driver's share can be measured from it.
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)

    def receive(self, t: float, now: float) -> list[AccessUnit]:
        """Access units completed by the pending datagrams, stamped with their kernel arrival time.

        `t` (wall time) stands in for a datagram the kernel did not stamp; `now` is monotonic.
        """
        out: list[AccessUnit] = []
        r = self.reassembler
        gaps = r.gaps
        for _ in range(MAX_READS):
            try:
                data, ancdata, _, source = self.sock.recvmsg(65536, _ANCILLARY)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. an ICMP error reported on the socket
                break
            if source[0] != self.drone_ip:
                self.foreign += 1
                warn_foreign(log, self.drone_id, "video", source, self.foreign)
                continue
            if not self.heard:
                self.heard = True
                log.info("drone %s: video datagrams arriving", self.drone_id)
            out += r.push(data, _kernel_stamp(ancdata, t))
        if r.gaps > gaps:
            log.info(
                "drone %s: video loss detected (%d so far), waiting for a key frame", self.drone_id, r.gaps
            )
        for au in out:
            self.health.record(au, now)
        return out

    def next_seq(self) -> int:
        seq = self.seq
        self.seq += 1
        return seq

    def status(self, now: float) -> VideoHealth | None:
        if not self.heard and not self.foreign:
            return None
        h = self.health
        fps, kbps = h.rates(now)
        return VideoHealth(
            fps=round(fps, 2),
            kbps=round(kbps, 1),
            frames=h.frames,
            key_frames=h.key_frames,
            gaps=self.reassembler.gaps,
            dropped=self.reassembler.dropped,
            age=None if h.last is None else round(now - h.last, 3),
            foreign_datagrams=self.foreign,
            publish_ms_p50=_round(h.publish_ms(0.5)),
            publish_ms_p99=_round(h.publish_ms(0.99)),
        )

    def close(self) -> None:
        self.sock.close()


def _round(ms: float | None) -> float | None:
    return None if ms is None else round(ms, 3)
