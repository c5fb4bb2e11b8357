"""The driver's I/O: every drone's UDP sockets on one thread with one selector, one timer for all cores.

The thread waits on all sockets with `selectors`, ticks each drone's safety
core every `tick_s` while that core has work in hand (or something for it
just arrived), and every core, the settled ones too (a hovering drone: only
the keepalive and idle timers, seconds long, run then), at most every
SETTLED_TICK_S, with the state datagrams that wake it anyway (or after
IDLE_TICK_S without one).
What Zenoh delivers (`command`, `controller`, `pose`, called by the edge's
callbacks on Zenoh's threads) goes into the core at once, under `lock`, and a
command's datagram leaves from that thread: no hand-over to the I/O thread
on a command's path. The I/O thread is then woken through a socket pair, so
that it ticks the busy core soon. What a core decides is executed under the
lock, so datagrams leave in the order the cores decided them: `Send` on the
drone's socket, everything else through the Zenoh edge's one `apply`
(services/driver/node.py). The status queryable reads a snapshot under the
lock. The drones' links (and their safety) run from the first moment,
router or not.
"""

from __future__ import annotations

import functools
import logging
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Protocol, cast

import msgpack

from common import keys, sdk
from common.models import DriverStatus, Event, VideoFrame
from services.driver.config import DriverConfig
from services.driver.guard import Guard, guard_tick, guarded_submit
from services.driver.ifwatch import Bound, WrongInterfaceWatch
from services.driver.link import DroneLink, warn_rarely
from services.driver.safety import Action, DroneSafety, Send
from services.driver.video_link import VideoLink

log = logging.getLogger(__name__)

# Settled cores are ticked with the state datagrams, and this long after the last tick when none
# comes (a little over the drone's 10 Hz state period, so that the datagrams, not the timer, wake the
# thread): their timers (keepalive, idle limit) are seconds long, and each wake-up of the I/O thread
# costs more than the tick itself (most of an idle driver's CPU).
IDLE_TICK_S = 0.15
# ... but not with every datagram: a fleet's datagrams wake the thread hundreds of times a second,
# and ticking every core on each wake-up made the driver's cost grow with the square of the fleet.
# A little under the state period, so that one drone's datagrams still tick its core each time.
SETTLED_TICK_S = 0.08

# codec.to_msgpack's encoding; one Packer saves building one per frame (the I/O thread's alone).
_packer = msgpack.Packer(use_bin_type=True)
_RECV_TIME_KEY = _packer.pack("recv_time")


@dataclass(eq=False)  # one object per drone, kept in sets by identity
class Drone:
    """Everything the driver keeps for one drone (what the core reads or changes: under IoLoop.lock)."""

    id: str
    link: DroneLink
    safety: DroneSafety
    video: VideoLink
    seq: int = 0
    controllers: set[str] = field(default_factory=set)
    bad_states: int = 0


@dataclass(slots=True)
class Effects:
    """What one step has for Zenoh, for one drone."""

    events: list[Event] = field(default_factory=list)
    state: bytes | None = None  # a StateFrame, msgpack (common.codec's encoding)
    video: list[VideoFrame] = field(default_factory=list)


class Edge(Protocol):
    """Where the effects meet Zenoh (services/driver/node.py); `apply` is called under IoLoop.lock for
    events (so they keep the cores' order), outside it for state and video frames."""

    def apply(self, drone: Drone, out: Effects) -> None: ...

    def router_up(self) -> bool | None:
        """Whether the session sees a router (None: no session yet, or it cannot tell)."""
        ...


class IoLoop:
    def __init__(self, cfg: DriverConfig, ids: list[str], edge: Edge, guard: Guard | None = None):
        self.cfg = cfg
        self.edge = edge
        self.guard = guard
        self.lock = threading.Lock()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._had_router = False
        self._prompted: set[str] = set()  # drones a Zenoh callback gave work, for the I/O thread's next pass
        self._router_up = True
        self.drones: dict[str, Drone] = {}
        self.watch: WrongInterfaceWatch | None = None
        try:
            for drone_id, addr in cfg.addresses(ids).items():
                link = DroneLink(drone_id, addr)
                try:
                    video = VideoLink(drone_id, addr, cfg.video_port)
                except Exception:
                    link.close()
                    raise
                self.drones[drone_id] = Drone(drone_id, link, DroneSafety(cfg, drone_id), video)
                log.info(
                    "drone %s: %s -> %s:%d, state on %s:%d%s",
                    drone_id,
                    addr.local_ip,
                    addr.drone_ip,
                    addr.drone_port,
                    addr.local_ip,
                    addr.state_port,
                    f", bound to {addr.interface} (command port {link.cmd_port})" if addr.interface else "",
                )
            bound = _bound_sockets(self.drones.values())
            if bound:
                self.watch = WrongInterfaceWatch(bound)
        except Exception:
            self.close()
            raise
        self._safeties = {i: d.safety for i, d in self.drones.items()}

    # ---- from Zenoh (any thread) -------------------------------------------

    def command(self, key: str, payload: bytes) -> None:
        """A payload on tello/<id>/cmd: admitted (or refused) and, when its slot is free, sent at once."""
        drone = self._drone_of(key)
        if drone is not None:
            with self.lock:  # as _step, and the drone marked for the I/O thread in the same section
                if actions := guarded_submit(self.guard, drone.safety, drone.id, payload, time.monotonic()):
                    self._execute(drone, actions)
                self._prompted.add(drone.id)
            self._wake()

    def controller(self, key: str, present: bool) -> None:
        """A controller token (tello/<id>/alive/control/<name>) came or went."""
        drone = self._drone_of(key)
        if drone is not None:
            name = key.rsplit("/", 1)[-1]
            with self.lock:  # one critical section: two callbacks never apply each other's sets late
                now = time.monotonic()
                if present:
                    drone.controllers.add(name)
                else:
                    drone.controllers.discard(name)
                if actions := drone.safety.set_controllers(frozenset(drone.controllers), now):
                    self._execute(drone, actions)
                self._prompted.add(drone.id)
            self._wake()

    def pose(self, payload: bytes) -> None:
        """A twin pose, of any drone (served here or not): the guard's separation needs them all."""
        if self.guard is not None:
            with self.lock:
                self.guard.on_pose_payload(payload, time.monotonic())

    def _drone_of(self, key: str) -> Drone | None:
        return self.drones.get(keys.served_id(key))  # None: another driver's drone (or no valid id)

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\0")
        except (BlockingIOError, OSError):
            pass  # the pair is full (the I/O thread is awake anyway) or closed (stopping)

    # ---- the I/O thread ----------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Serve every drone until `stop` is set and every flying drone has landed (or the wait is over)."""
        sel = selectors.DefaultSelector()
        for drone in self.drones.values():
            sel.register(drone.link.cmd_sock, selectors.EVENT_READ, (drone, True))
            sel.register(drone.link.state_sock, selectors.EVENT_READ, (drone, False))
            sel.register(drone.video.sock, selectors.EVENT_READ, drone.video)
        sel.register(self._wake_r, selectors.EVENT_READ, None)
        if self.watch is not None:
            sel.register(self.watch.sock, selectors.EVENT_READ, self.watch)
        tick_s = self.cfg.tick_s
        next_full = next_busy = next_router = last_full = time.monotonic()
        # The cores with work in hand (a command queued or in flight, a fail-safe, a link not up), ticked
        # every tick_s; the settled rest only on the full ticks. One busy drone of a fleet (a keepalive in
        # flight: hundreds a minute in a large fleet) used to have every core ticked every tick_s.
        busy: set[Drone] = set(self.drones.values())
        stopping = False
        try:
            while True:
                heard: list[Drone] = []  # drones whose state datagrams came in
                prompted: list[Drone] = []  # a reply, a command or a controller change: busy at once
                wake_at = min(next_full, next_busy)
                for key, _ in sel.select(max(0.0, wake_at - time.monotonic())):
                    data = key.data
                    if data is None:
                        self._drain_wakeups()
                        prompted += self._take_prompted()
                    elif isinstance(data, VideoLink):
                        self._video(data)
                    elif isinstance(data, WrongInterfaceWatch):
                        data.drain()
                    else:
                        drone, is_cmd = data
                        if is_cmd:
                            prompted.append(drone)
                            for reply in drone.link.replies():
                                self._step(drone, lambda now: drone.safety.on_reply(reply, now))
                        else:
                            heard.append(drone)
                            for datagram in drone.link.states():
                                self._state(drone, datagram)
                now = time.monotonic()
                prompted += self._unsettled(d for d in heard if d not in busy)
                if prompted:
                    busy.update(prompted)
                    next_busy = min(next_busy, now + tick_s)
                full = now >= next_full or (bool(heard) and now - last_full >= SETTLED_TICK_S)
                if full or (busy and now >= next_busy):
                    ticked = list(self.drones.values()) if full else list(busy)
                    with self.lock:
                        at = time.monotonic()  # after the lock: a core's `now` is when its datagrams leave
                        for drone in ticked:
                            if actions := drone.safety.tick(at):
                                self._execute(drone, actions)
                        if self.guard is not None:
                            for drone_id, actions in guard_tick(self.guard, self._safeties, at).items():
                                self._execute(self.drones[drone_id], actions)
                                busy.add(self.drones[drone_id])
                        if stopping:
                            busy = set(self.drones.values())
                        else:
                            busy.difference_update(ticked)
                            busy.update(d for d in ticked if not _settled(d))
                    if full:
                        last_full, next_full = now, now + IDLE_TICK_S
                    next_busy = now + tick_s if busy else math.inf
                if now >= next_router:
                    next_router = now + self.cfg.router_check_s
                    if self._check_router(now):
                        busy = set(self.drones.values())
                        next_busy = min(next_busy, now + tick_s)
                if stop.is_set() and not stopping:
                    stopping = True
                    log.info(
                        "stopping: landing every flying drone first (at most %g s)", self.cfg.land_wait_s
                    )
                    for drone in self.drones.values():
                        self._step(drone, drone.safety.begin_stop)
                    busy = set(self.drones.values())
                    next_busy = min(next_busy, now + tick_s)
                if stopping and all(d.safety.stop_done(now) for d in self.drones.values()):
                    break
        finally:
            sel.close()

    def _unsettled(self, drones: Iterable[Drone]) -> list[Drone]:
        """Those of `drones` whose core has something to send, await or time out soon."""
        with self.lock:
            return [d for d in drones if not _settled(d)]

    def _take_prompted(self) -> list[Drone]:
        """The drones that a command or a controller change gave work since the last call."""
        with self.lock:
            ids, self._prompted = self._prompted, set()
        return [self.drones[i] for i in ids]

    def _step(self, drone: Drone, step: Callable[[float], list[Action]]) -> None:
        """`step(now)` runs here, under the lock, before the caller moves on.

        The clock is read after the lock is taken: a time read before waiting
        for it would be older than the datagrams the core sends, and the
        pacing, measured from that time, would let the next one out early.
        """
        with self.lock:
            if actions := step(time.monotonic()):
                self._execute(drone, actions)

    def _execute(self, drone: Drone, actions: list[Action]) -> None:
        """Under the lock: datagrams first (a command's latency is its datagram's), then the events."""
        events: list[Event] = []
        for action in actions:
            if isinstance(action, Send):
                drone.link.send(action.text)
            else:
                events.append(action)
        if events:
            self.edge.apply(drone, Effects(events=events))

    def _state(self, drone: Drone, data: bytes) -> None:
        try:
            fields = sdk.state_fields(data)
        except sdk.StateParseError as exc:
            drone.bad_states += 1
            warn_rarely(
                log,
                drone.bad_states,
                "drone %s: bad state datagram (%d so far): %s",
                drone.id,
                drone.bad_states,
                exc,
            )
            return
        payload = frame_payload(drone.id, drone.seq, time.time(), fields)
        drone.seq += 1
        with self.lock:  # as _step does, without a closure per frame
            if actions := drone.safety.on_state(
                cast(int, fields["bat"]), cast(int, fields["h"]), time.monotonic()
            ):
                self._execute(drone, actions)
        self.edge.apply(drone, Effects(state=payload))

    def _video(self, video: VideoLink) -> None:
        drone = self.drones[video.drone_id]
        with self.lock:
            units = video.receive(time.time(), time.monotonic())
        if units:
            frames = [
                VideoFrame(id=drone.id, seq=video.next_seq(), recv_time=au.t, key=au.key, data=au.data)
                for au in units
            ]
            self.edge.apply(drone, Effects(video=frames))

    def _drain_wakeups(self) -> None:
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def _check_router(self, now: float) -> bool:
        """True when the router came or went (every core was told)."""
        up = self.edge.router_up()
        if up is None:
            return False
        if up:
            self._had_router = True
        if not self._had_router or up == self._router_up:
            return False  # a peer-mode session without a router has none to lose
        self._router_up = up
        if up:
            log.info("router back: waiting for the controllers' tokens")
        else:
            log.warning(
                "router lost: every controller counts as lost (hover, land after %g s)", self.cfg.grace_s
            )
        for drone in self.drones.values():
            self._step(drone, lambda at: drone.safety.set_router(up, at))
        return True

    def status(self, drone: Drone) -> DriverStatus:
        """tello/<id>/driver/status: the core's view and the sockets' counts (safe from any thread)."""
        with self.lock:
            now = time.monotonic()
            core = drone.safety.status(now)
            video = drone.video.status(now)
        return core.model_copy(
            update={
                "foreign_datagrams": drone.link.foreign,
                "interface": drone.link.addr.interface,
                "wrong_interface": 0 if self.watch is None else self.watch.counts[drone.id],
                "video": video,
            }
        )

    def close(self) -> None:
        for drone in self.drones.values():
            drone.link.close()
            drone.video.close()
        if self.watch is not None:
            self.watch.close()
        self._wake_r.close()
        self._wake_w.close()


def frame_payload(drone_id: str, seq: int, recv_time: float, fields: dict[str, sdk.StateValue]) -> bytes:
    """tello/<id>/state's payload: byte for byte codec.to_msgpack of the StateFrame, without building it.

    sdk.state_fields gives exactly the frame's values in its fields' order, so
    the model's validation and dump (most of a frame's cost) add nothing here.
    The map is joined from its parts, as msgpack lays a map out (a header with
    the count, then key and value after key and value): the drone's constant
    first pair, the two per frame, and the fields packed as one map whose own
    header is cut off, which saves merging them into a new dict every frame.
    """
    packed = _packer.pack(fields)
    return b"".join(
        (
            _packer.pack_map_header(3 + len(fields)),
            _id_pair(drone_id),
            _packer.pack(seq),
            _RECV_TIME_KEY,
            _packer.pack(recv_time),
            packed[len(_packer.pack_map_header(len(fields))) :],
        )
    )


@functools.cache
def _id_pair(drone_id: str) -> bytes:
    """The packed `"id": <id>` pair and the `"seq"` key after it, the same in every frame of a drone."""
    return _packer.pack("id") + _packer.pack(drone_id) + _packer.pack("seq")


def _settled(drone: Drone) -> bool:
    """No command to send, await or time out soon, no fail-safe or timer running: only the keepalive and
    idle timers, seconds long (a drone hovering, or down). Under IoLoop.lock."""
    s, fs = drone.safety.sched, drone.safety.fs
    return (
        s.link == "up"
        and not s.queue
        and s.rc is None
        and s.urgent is None
        and s.inflight is None
        and fs.failsafe is None
        and fs.deadman_since is None
        and fs.idle_since is None
    )


def _bound_sockets(drones: Iterable[Drone]) -> list[Bound]:
    """The sockets of the drones bound to an interface, as the wrong-interface watch matches them."""
    out: list[Bound] = []
    for d in drones:
        addr = d.link.addr
        if addr.interface is None:
            continue
        ifindex = socket.if_nametoindex(addr.interface)
        out.append(Bound(d.id, ifindex, addr.local_ip, d.link.cmd_port))
        out.append(Bound(d.id, ifindex, addr.local_ip, addr.state_port))
    return out
