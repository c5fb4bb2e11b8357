"""The UDP edge: one socket per simulated drone on its own address, all served by one selector loop.

Replies and state leave from the drone's own socket (clients match them by
the drone's source address). State goes to (ip that last sent `command`,
state_port) at state_hz. With an interface per drone (plain Tellos in a
fleet, for the tests), drones may share one address: each socket is bound to
its drone's device as well (SO_BINDTODEVICE). Bad datagrams get `error` (not text) or are
ignored (empty, oversize); nothing a client sends can stop the loop.
"""

from __future__ import annotations

import errno
import heapq
import logging
import selectors
import socket
import struct
import threading
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol

from common import sdk
from common.models import SimFaults, SimTruth
from services.sim.camera import Cameras
from services.sim.drone import Addr, SimReply
from services.sim.world import World

log = logging.getLogger(__name__)

MAX_DATAGRAM = 1024  # longer command datagrams are ignored
RECV_BUFFER = 65536
MAX_READS_PER_WAKE = 64  # per socket, so one flooding client cannot starve the others
STATE_SLOTS = 10
# The kernel's receive time of each command datagram (Linux; Python names neither constant): what a
# drone's truth reports as a command's arrival, so a stalled loop does not make paced datagrams look bunched.
SO_TIMESTAMPNS = 35
TIMESPEC = struct.Struct("@qq")
ANCILLARY_SIZE = socket.CMSG_SPACE(TIMESPEC.size)
# The SDK's reads (`battery?` ...) by the bytes a client sends: the commands the SDK table answers with a value.
READS = {name.encode(): name for name, spec in sdk.COMMANDS.items() if spec.reply is sdk.Reply.VALUE}


class SimBindError(RuntimeError):
    """A drone address that cannot be bound; the message says which and why."""


class Edge(Protocol):
    """What the loop needs from the Zenoh side (services.sim.node.SimNode)."""

    def ready(self) -> bool: ...

    def publish_truths(self, indices: Sequence[int], truths: list[SimTruth]) -> None: ...

    def pending_faults(self) -> list[tuple[int, SimFaults]]: ...


# A datagram as read: drone index, bytes, sender, receive time (sim clock), kernel arrival stamp.
_Inbound = tuple[int, bytes, Addr, float, float | None]


class _Outgoing(NamedTuple):  # ordered as a tuple, in C: by due time, then by seq (unique)
    due: float
    seq: int
    drone: int  # its index
    data: bytes
    addr: Addr


class UdpServer:
    def __init__(
        self,
        world: World,
        addresses: list[Addr],
        physics_hz: float,
        state_hz: float,
        edge: Edge | None = None,
        cameras: Cameras | None = None,
        interfaces: list[str] | None = None,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ):
        self.world = world
        self.addresses = addresses
        self.interfaces = interfaces
        self.physics_period = 1.0 / physics_hz
        self.state_period = 1.0 / state_hz
        # Real drones are not synchronised: the fleet's state datagrams are spread over
        # STATE_SLOTS slots of the period, not sent in one burst that the driver and
        # the twin would then queue behind.
        self.state_slots = max(1, min(len(addresses), STATE_SLOTS))
        self.edge = edge
        self.cameras = cameras
        self.clock = clock
        self.wall = wall
        self.socks: list[socket.socket] = []
        self.selector = selectors.DefaultSelector()
        self._out: list[_Outgoing] = []
        self._seq = 0
        self._next_physics = 0.0
        self._max_late_steps = 1

    def open(self) -> None:
        for index, addr in enumerate(self.addresses):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            where = f"{addr[0]}:{addr[1]}"
            try:
                if self.interfaces is not None:
                    where += f" on {self.interfaces[index]}"
                    sock.setsockopt(
                        socket.SOL_SOCKET, socket.SO_BINDTODEVICE, self.interfaces[index].encode()
                    )
                sock.bind(addr)
            except OSError as exc:
                sock.close()
                self.close()
                why: str | None  # OSError.strerror is None when the error has no errno
                if exc.errno == errno.EADDRINUSE:
                    why = "in use (is another sim running?)"
                elif exc.errno == errno.EPERM:
                    why = "binding to an interface needs root or CAP_NET_RAW"
                else:
                    why = exc.strerror
                raise SimBindError(f"cannot bind {where}: {why}") from None
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            sock.setblocking(False)
            self.selector.register(sock, selectors.EVENT_READ, index)
            self.socks.append(sock)
        log.info(
            "sim: %d drone(s) on %s:%d .. %s:%d", len(self.socks), *self.addresses[0], *self.addresses[-1]
        )

    def close(self) -> None:
        if self.cameras is not None:
            self.cameras.close()
        for sock in self.socks:
            try:
                self.selector.unregister(sock)
            except (KeyError, ValueError):
                pass
            sock.close()
        self.socks = []
        self.selector.close()

    def run(self, stop: threading.Event) -> None:
        now = self.clock()
        self._next_physics = now
        next_state = now
        slot = 0
        slot_period = self.state_period / self.state_slots
        # A fleet without tasks does not wake for its physics steps: they run late, each at its own
        # time, before anything reads the world (a datagram, a state tick, a frame, a fault), so they
        # come out as they would have on time, at a fraction of the wake-ups.
        self._max_late_steps = int(slot_period / self.physics_period) + 1
        while not stop.is_set():
            due = min(next_state, self._out[0].due if self._out else next_state)
            if self.world.busy:
                due = min(due, self._next_physics)
            next_frame = self.cameras.next_time() if self.cameras is not None else float("inf")
            due = min(due, next_frame)
            timeout = max(0.0, due - self.clock())
            ready = self.selector.select(timeout)
            inbound = [d for key, _ in ready for d in self._read(key.fileobj, key.data)]  # type: ignore[arg-type]
            faults = self.edge.pending_faults() if self.edge is not None else []
            if inbound and not faults and not self.world.busy:
                inbound = self._answer_reads_first(inbound)
            # With no task and nothing to handle, the step due now joins the late ones: it has nothing
            # to follow, and nothing waits for what it does.
            self._catch_up(self.clock(), with_due=not (inbound or faults or self.world.busy))
            for index, fault in faults:  # first: a fault put before a datagram arrived applies to it
                self.world.apply_faults(index, fault)
            for datagram in inbound:
                self._datagram(*datagram)
            now = self.clock()
            if now >= self._next_physics:
                self._physics_at(now)
                self._next_physics += self.physics_period
                if self._next_physics < now:
                    self._next_physics = now + self.physics_period
            if now >= next_state:
                self._state_tick(now, slot)
                slot = (slot + 1) % self.state_slots
                next_state += slot_period
                if next_state < now:
                    next_state = now + slot_period
            if now >= next_frame:
                self._video_tick(now)
            self._flush(self.clock())

    def _catch_up(self, now: float, with_due: bool = False) -> None:
        """The physics steps that ran late, each at its own time, in one World.step_many, up to the
        one due last, which runs at `now` after the datagrams (or, `with_due`, joins them at its own
        time). A loop behind by more than it ever defers (a stalled process) leaves the rest of the
        gap to the step at `now`, which World.step caps."""
        times: list[float] = []
        last = now if with_due else now - self.physics_period
        while self._next_physics <= last and len(times) < self._max_late_steps:
            times.append(self._next_physics)
            self._next_physics += self.physics_period
        for drone, reply in self.world.step_many(times):
            self._queue_reply(drone.i, reply, times[-1])

    def _physics_at(self, t: float) -> None:
        for drone, reply in self.world.step(t):
            self._queue_reply(drone.i, reply, t)

    # ---- inbound -------------------------------------------------------

    def _read(self, sock: socket.socket, index: int) -> list[_Inbound]:
        out: list[_Inbound] = []
        for _ in range(MAX_READS_PER_WAKE):
            try:
                data, ancillary, _, addr = sock.recvmsg(RECV_BUFFER, ANCILLARY_SIZE)
            except BlockingIOError:
                break
            except OSError as exc:
                log.debug("drone %s: recv: %s", self.world.drones[index].id, exc)
                break
            out.append((index, data, addr, self.clock(), _arrival(ancillary)))
        return out

    def _answer_reads_first(self, inbound: list[_Inbound]) -> list[_Inbound]:
        """Answer the reads (`battery?` ...) before the late physics steps run; each answer leaves at once.

        Steps run late only while no drone has a task, so what a read tells
        is at most one state slot old, while waiting for the catch-up would
        add its steps to every read's round trip. A drone's datagrams after
        its first other command wait, so that its commands keep their order.
        """
        rest: list[_Inbound] = []
        held: set[int] = set()
        world = self.world
        for datagram in inbound:
            index, data, addr, now, arrived = datagram
            name = READS.get(data.strip()) if index not in held else None
            if name is None:
                held.add(index)
                rest.append(datagram)
                continue
            if world.drones[index].faults.link_cut:
                continue  # not taken in, as _datagram drops it
            for reply in world.read(index, name, addr):
                if reply.delay > 0.0:
                    self._queue_reply(index, reply, now)
                else:
                    self._flush(now)  # what came due before the read leaves before its answer
                    self._send(index, reply.text.encode(), addr)
            world.hear(index, name, now, arrived)
        return rest

    def _datagram(
        self, index: int, data: bytes, addr: Addr, now: float, arrived: float | None = None
    ) -> None:
        drone = self.world.drones[index]
        if drone.faults.link_cut or not data.strip():
            return
        if len(data) > MAX_DATAGRAM:
            log.warning("drone %s: ignored a %d-byte datagram from %s:%d", drone.id, len(data), *addr)
            return
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            text = ""
        if not text or not all(c.isprintable() or c in "\r\n\t" for c in text):
            log.warning("drone %s: datagram from %s:%d is not SDK text -> error", drone.id, *addr)
            self._queue_reply(index, SimReply("error", addr, 0.0), now)
            return
        try:
            replies = self.world.handle(index, text, addr, now, arrived)
        except Exception:
            log.exception("drone %s: command %r failed", drone.id, text[:40])
            replies = [SimReply("error", addr, 0.0)]
        for reply in replies:
            self._queue_reply(index, reply, now)
        self._switch_camera(index, now)

    # ---- outbound ------------------------------------------------------

    def _queue_reply(self, index: int, reply: SimReply, now: float) -> None:
        self._push(index, reply.text.encode(), reply.addr, now + reply.delay)

    def _push(self, index: int, data: bytes, addr: Addr, due: float) -> None:
        self._seq += 1
        heapq.heappush(self._out, _Outgoing(due, self._seq, index, data, addr))

    def _state_tick(self, now: float, slot: int) -> None:
        indices = range(slot, len(self.world.drones), self.state_slots)
        states = self.world.states(indices)
        self._flush(now)  # what came due first leaves first
        for i, values in zip(indices, states):
            drone = self.world.drones[i]
            f = drone.faults
            if drone.state_addr is None or not f.state_stream or f.link_cut:
                continue
            if f.latency_s > 0.0:
                self._push(i, self.world.datagram(values), drone.state_addr, now + f.latency_s)
            else:  # due now: it leaves now, not through the queue, and before its truth
                self._send(i, self.world.datagram(values), drone.state_addr)
        if self.edge is not None and self.edge.ready():
            self.edge.publish_truths(indices, self.world.truths(self.wall(), indices))

    def _switch_camera(self, index: int, now: float) -> None:
        """A drone's camera follows its `streamon`/`streamoff`, which only a datagram can change."""
        if self.cameras is None:
            return
        drone = self.world.drones[index]
        self.cameras.set_on(index, drone.video_on and drone.video_addr is not None, now)

    def _video_tick(self, now: float) -> None:
        """Render, encode and queue the next frame of every camera that is due (rendered even when
        the link is cut, as a real drone's camera keeps running)."""
        assert self.cameras is not None
        for i in self.cameras.due(now):
            drone = self.world.drones[i]
            datagrams = self.cameras.frame(i, self.world.camera_pose(i), now)
            addr = drone.video_addr
            if addr is None or drone.faults.link_cut:
                continue
            due = now + drone.faults.latency_s
            for data in datagrams:
                self._push(i, data, addr, due)

    def _flush(self, now: float) -> None:
        while self._out and self._out[0].due <= now:
            item = heapq.heappop(self._out)
            if not self.world.drones[item.drone].faults.link_cut:
                self._send(item.drone, item.data, item.addr)

    def _send(self, index: int, data: bytes, addr: Addr) -> None:
        try:
            self.socks[index].sendto(data, addr)
        except OSError as exc:
            log.debug("drone %s: send to %s:%d failed: %s", self.world.drones[index].id, *addr, exc)


def _arrival(ancillary: list[tuple[int, int, bytes]]) -> float | None:
    """The kernel's receive timestamp (Unix time, s) of a datagram, None if it gave none."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= TIMESPEC.size:
            sec, nsec = TIMESPEC.unpack_from(data)
            return sec + nsec * 1e-9
    return None
