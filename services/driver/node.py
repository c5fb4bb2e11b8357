"""The driver process: one I/O thread over every drone's UDP sockets, and the Zenoh edge.

The I/O thread waits on all sockets with `selectors`, ticks every drone's
safety core every `tick_s` while any core has work in hand (or something just
arrived), and with each state datagram (or after IDLE_TICK_S without one)
while all are settled (a hovering drone: only the keepalive and idle timers,
seconds long, run then), and executes what the core decides. Zenoh
callbacks only put what arrived into a queue (commands, controller tokens)
and wake the I/O thread through a socket pair, so that a command does not
wait for the next tick;
the status queryable reads a snapshot under a lock. The Zenoh session is a
`BackgroundSession` (common.service): opened on its own thread and retried
with the shared back-off until a router answers, while the drones' links
(and their safety) run from the first moment, router or not.
"""

from __future__ import annotations

import logging
import queue
import selectors
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import zenoh
from pydantic import BaseModel

from common import codec, keys, sdk
from common.models import DriverStatus, Event, StateFrame, VideoFrame
from common.service import BackgroundSession
from common.session import MSGPACK_ENCODING, msgpack_publisher, reply_msg
from services.driver.config import DriverConfig
from services.driver.guard import Guard, guard_tick, guarded_submit
from services.driver.ifwatch import Bound, WrongInterfaceWatch
from services.driver.link import DroneLink
from services.driver.safety import Action, DroneSafety, Send
from services.driver.video_link import VideoLink

log = logging.getLogger(__name__)

# Settled cores are ticked with each state datagram, and this long after the last tick when none
# comes (a little over the drone's 10 Hz state period, so that the datagrams, not the timer, wake the
# thread): their timers (keepalive, idle limit) are seconds long, and each wake-up of the I/O thread
# costs more than the tick itself (most of an idle driver's CPU).
IDLE_TICK_S = 0.15

_QUIET = {"accepted", "sent", "answered"}
_LOUD = {"failed", "failsafe", "battery"}


@dataclass
class Drone:
    """Everything the driver keeps for one drone."""

    id: str
    link: DroneLink
    safety: DroneSafety
    video: VideoLink
    seq: int = 0
    controllers: set[str] = field(default_factory=set)
    bad_states: int = 0
    state_pub: zenoh.Publisher | None = None
    events_pub: zenoh.Publisher | None = None
    video_pub: zenoh.Publisher | None = None


@dataclass(frozen=True)
class Inbound:
    """Something a Zenoh callback received, handled later on the I/O thread."""

    kind: str  # "cmd", "control" or "pose"
    key: str
    payload: bytes = b""
    present: bool = True


class Driver:
    def __init__(self, cfg: DriverConfig, ids: list[str], zenoh_arg: str | None, guard: Guard | None = None):
        self.cfg = cfg
        self.guard = guard
        self.zenoh = BackgroundSession(zenoh_arg, "driver", on_open=self._declare)
        self.inbox: queue.SimpleQueue[Inbound] = queue.SimpleQueue()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self.lock = threading.Lock()
        self._decls: list[object] = []
        self._had_router = False
        self._router_up = True
        self.outbox = Outbox()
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
            self._close_links()
            raise

    # ---- the I/O thread ----------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        self.zenoh.start()
        sel = selectors.DefaultSelector()
        for drone in self.drones.values():
            sel.register(drone.link.cmd_sock, selectors.EVENT_READ, (drone, True))
            sel.register(drone.link.state_sock, selectors.EVENT_READ, (drone, False))
            sel.register(drone.video.sock, selectors.EVENT_READ, drone.video)
        sel.register(self._wake_r, selectors.EVENT_READ, None)
        if self.watch is not None:
            sel.register(self.watch.sock, selectors.EVENT_READ, self.watch)
        tick_s = self.cfg.tick_s
        next_tick = next_router = time.monotonic()
        stopping = settled = False
        try:
            while True:
                prompt = False  # a reply, a command or a controller change: the core acts on it at once
                states = False
                for key, _ in sel.select(max(0.0, next_tick - time.monotonic())):
                    if key.data is None:
                        self._drain_wakeups()
                        prompt = True
                        continue
                    if isinstance(key.data, VideoLink):
                        self._video(key.data)
                        continue
                    if isinstance(key.data, WrongInterfaceWatch):
                        key.data.drain()
                        continue
                    drone, is_cmd = key.data
                    prompt = prompt or is_cmd
                    states = states or not is_cmd
                    if is_cmd:
                        for reply in drone.link.replies():
                            self._apply(drone, lambda: drone.safety.on_reply(reply, time.monotonic()))
                    else:
                        for data in drone.link.states():
                            self._state(drone, data)
                self._drain_inbox()
                now = time.monotonic()
                if now >= next_tick or (states and settled):
                    with self.lock:
                        due = [(d, d.safety.tick(now)) for d in self.drones.values()]
                    for drone, actions in due:
                        if actions:
                            self._execute(drone, actions)
                    with self.lock:
                        held = guard_tick(self.guard, {i: d.safety for i, d in self.drones.items()}, now)
                    for drone_id, actions in held.items():
                        self._execute(self.drones[drone_id], actions)
                    settled = not stopping and self._settled()
                    next_tick = now + (IDLE_TICK_S if settled else tick_s)
                elif prompt or (states and not self._settled()):
                    next_tick = min(next_tick, now + tick_s)
                if now >= next_router:
                    next_router = now + self.cfg.router_check_s
                    if self._check_router(now):
                        next_tick = min(next_tick, now + tick_s)
                if stop.is_set() and not stopping:
                    stopping = True
                    log.info(
                        "stopping: landing every flying drone first (at most %g s)", self.cfg.land_wait_s
                    )
                    for drone in self.drones.values():
                        self._apply(drone, lambda: drone.safety.begin_stop(now))
                    next_tick = min(next_tick, now + tick_s)
                if stopping and all(d.safety.stop_done(now) for d in self.drones.values()):
                    break
        finally:
            sel.close()
            self._close_zenoh()
            self._close_links()
            log.info("driver stopped")

    def _settled(self) -> bool:
        """True when no core has anything to send, await or time out soon (a drone hovering, or down)."""
        with self.lock:
            return all(
                s.link == "up"
                and not s.queue
                and s.rc is None
                and s.urgent is None
                and s.inflight is None
                and fs.failsafe is None
                and fs.deadman_since is None
                and fs.idle_since is None
                for s, fs in ((d.safety.sched, d.safety.fs) for d in self.drones.values())
            )

    def _apply(self, drone: Drone, step: Callable[[], list[Action]]) -> None:
        # `step` runs here, under the lock, before the caller's loop moves on.
        with self.lock:
            actions = step()
        self._execute(drone, actions)

    def _execute(self, drone: Drone, actions: list[Action]) -> None:
        for action in actions:
            if isinstance(action, Send):
                drone.link.send(action.text)
            else:
                self._event(drone, action)

    def _event(self, drone: Drone, event: Event) -> None:
        loud = event.type in _LOUD or event.state == "lost"
        level = logging.DEBUG if event.type in _QUIET else logging.WARNING if loud else logging.INFO
        if log.isEnabledFor(level):
            fields = event.model_dump(exclude_none=True, exclude={"type", "id", "t"})
            details = " ".join(f"{k}={v}" for k, v in fields.items())
            log.log(level, "drone %s: %s %s", drone.id, event.type, details)
        pub = drone.events_pub
        if pub is not None:
            self.outbox.put(pub, event)

    def _state(self, drone: Drone, data: bytes) -> None:
        now = time.monotonic()
        try:
            frame = StateFrame.from_datagram(drone.id, drone.seq, time.time(), data)
        except sdk.StateParseError as exc:
            drone.bad_states += 1
            if drone.bad_states == 1 or drone.bad_states % 100 == 0:
                log.warning("drone %s: bad state datagram (%d so far): %s", drone.id, drone.bad_states, exc)
            return
        drone.seq += 1
        self._apply(drone, lambda: drone.safety.on_state(frame.bat, frame.h, now))
        pub = drone.state_pub
        if pub is not None:
            self.outbox.put(pub, frame)

    def _video(self, video: VideoLink) -> None:
        """Publish each completed access unit at once (no outbox: a frame is worth most when new)."""
        drone = self.drones[video.drone_id]
        with self.lock:
            units = video.receive(time.time(), time.monotonic())
        pub = drone.video_pub
        for au in units:
            frame = VideoFrame(id=drone.id, seq=video.next_seq(), recv_time=au.t, key=au.key, data=au.data)
            if pub is not None:
                try:
                    pub.put(codec.to_msgpack_binary(frame))
                except zenoh.ZError as exc:
                    log.debug("drone %s: video frame not published: %s", drone.id, exc)
                    continue
                with self.lock:  # the status thread reads the latencies
                    video.health.published(time.time() - au.t)

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\0")
        except (BlockingIOError, OSError):
            pass  # the pair is full (the I/O thread is awake anyway) or closed (stopping)

    def _drain_wakeups(self) -> None:
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def _drain_inbox(self) -> None:
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return
            if item.kind == "pose":
                if self.guard is not None:  # every drone's pose, served here or not: separation
                    self.guard.on_pose_payload(item.payload, time.monotonic())
                continue
            try:
                drone_id = keys.drone_id_of(item.key)
            except (ValueError, keys.InvalidDroneId):
                continue
            drone = self.drones.get(drone_id)
            if drone is None:
                continue  # another driver's drone
            now = time.monotonic()
            if item.kind == "cmd":
                self._apply(
                    drone, lambda: guarded_submit(self.guard, drone.safety, drone.id, item.payload, now)
                )
            else:
                name = item.key.rsplit("/", 1)[-1]
                if item.present:
                    drone.controllers.add(name)
                else:
                    drone.controllers.discard(name)
                names = frozenset(drone.controllers)
                self._apply(drone, lambda: drone.safety.set_controllers(names, now))

    def _check_router(self, now: float) -> bool:
        """True when the router came or went (every core was told)."""
        session = self.zenoh.session
        if session is None:
            return False
        try:
            up = bool(session.info.routers_zid())
        except zenoh.ZError:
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
            self._apply(drone, lambda: drone.safety.set_router(up, now))
        return True

    # ---- the Zenoh edge ----------------------------------------------------

    def _declare(self, session: zenoh.Session) -> None:
        inbox = self.inbox

        def on_cmd(sample: zenoh.Sample) -> None:
            inbox.put(Inbound("cmd", str(sample.key_expr), sample.payload.to_bytes()))
            self._wake()

        def on_control(sample: zenoh.Sample) -> None:
            inbox.put(Inbound("control", str(sample.key_expr), present=sample.kind == zenoh.SampleKind.PUT))
            self._wake()

        def on_pose(sample: zenoh.Sample) -> None:
            inbox.put(Inbound("pose", str(sample.key_expr), sample.payload.to_bytes()))

        self._decls.append(session.declare_subscriber(keys.cmd(keys.ANY), on_cmd))
        if self.guard is not None:
            self._decls.append(session.declare_subscriber(keys.twin_pose(keys.ANY), on_pose))
        self._decls.append(
            session.liveliness().declare_subscriber(
                keys.alive_control_all(keys.ANY), on_control, history=True
            )
        )
        self._decls.append(session.declare_queryable(keys.driver_status(keys.ANY), self._on_status_query))
        for drone in self.drones.values():
            self._decls.append(session.liveliness().declare_token(keys.alive(drone.id, "driver")))
            drone.state_pub = msgpack_publisher(session, keys.state(drone.id))
            # BLOCK, as for state: an outcome event lost in a burst would leave a client guessing
            # (publishing runs on the outbox thread, so a slow router never stalls the I/O loop).
            drone.events_pub = msgpack_publisher(session, keys.events(drone.id))
            # DROP and express: a congested router loses frames (subscribers see the seq gap and
            # wait for the next key frame) rather than stall the I/O thread or delay the stream.
            drone.video_pub = session.declare_publisher(
                keys.video(drone.id),
                encoding=MSGPACK_ENCODING,
                congestion_control=zenoh.CongestionControl.DROP,
                express=True,
            )

    def _on_status_query(self, query: zenoh.Query) -> None:
        asked = zenoh.KeyExpr(str(query.key_expr))
        for drone in self.drones.values():
            key = keys.driver_status(drone.id)
            if asked.intersects(zenoh.KeyExpr(key)):
                reply_msg(query, key, self.status(drone))

    def status(self, drone: Drone) -> DriverStatus:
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

    def _close_zenoh(self) -> None:
        for drone in self.drones.values():
            drone.state_pub = drone.events_pub = drone.video_pub = None
        self.outbox.close()  # drains what is queued into the still open session
        self.zenoh.close()
        self._decls.clear()

    def _close_links(self) -> None:
        for drone in self.drones.values():
            drone.link.close()
            drone.video.close()
        if self.watch is not None:
            self.watch.close()
        self._wake_r.close()
        self._wake_w.close()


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


class Outbox:
    """Publishes on its own thread, so that a stalled router never stalls the drones' safety loop.

    Bounded: when the publisher falls that far behind, new messages are dropped and counted.
    """

    def __init__(self, maxsize: int = 20000):
        self.queue: queue.Queue[tuple[zenoh.Publisher, BaseModel] | None] = queue.Queue(maxsize)
        self.dropped = 0
        self.thread = threading.Thread(target=self._run, name="zenoh-publish", daemon=True)
        self.thread.start()

    def put(self, pub: zenoh.Publisher, msg: BaseModel) -> None:
        try:
            self.queue.put_nowait((pub, msg))
        except queue.Full:
            self.dropped += 1
            if self.dropped == 1 or self.dropped % 1000 == 0:
                log.warning("Zenoh is not keeping up: %d message(s) dropped", self.dropped)

    def _run(self) -> None:
        while (item := self.queue.get()) is not None:
            pub, msg = item
            try:
                pub.put(codec.to_msgpack(msg))
            except zenoh.ZError as exc:
                log.debug("not published: %s", exc)

    def close(self, timeout: float = 2.0) -> None:
        try:
            self.queue.put(None, timeout=timeout)
        except queue.Full:
            return
        self.thread.join(timeout)
