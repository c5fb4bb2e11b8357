"""The driver's safety core for one drone: queue, pacing, retries and fail-safe decisions.

Pure: no sockets, no Zenoh, no clock of its own. The edges feed it what
happened (a command, a reply, a state frame, a controller change) together
with the monotonic time `now`, call `tick(now)` often (every ~10 ms), and
execute the actions it returns: `Send` a datagram to the drone, `Note` an
event for tello/<id>/events.

Rules (DESIGN.md, "Safety rules of the driver"):
- at most one datagram per pacing interval; `emergency` goes out at once;
- one answered command in flight; `land`, `stop` and `emergency` jump the
  queue, discard it and supersede the command in flight (the drone never
  answers an interrupted move);
- `rc` is latest-wins and is sent even while a long move is in flight;
- a command harmless to repeat (`sdk.CommandSpec.repeatable`: `command`,
  reads, `speed`, `stop`, `land`, `emergency`) is tried `tries` times; any
  other (a move, `takeoff`) is sent once: UDP loses the drone's `ok` as
  often as the command, and a second `forward 500` would fly 5 m more. When
  its answer is late the keepalive read probes the link: answered, the
  command is `failed` (not repeated, outcome unknown) and the queue goes on;
- after the last try of a repeatable command (or probe) without answer the
  link is lost and the driver lands (repeatedly) until the state shows the
  drone on the ground, or nothing has come from it for `gone_s`;
- an `error` answer to a flight command while flying lands the drone, except the mission-pad
  answer "Not valid marker": the drone did not see the pad and hovers where it is;
- `wifi` and `ap` change how the drone is reached: refused unless `allow_network_change`;
  `reboot` and `ap` restart the drone: refused while it flies;
- battery below `battery_warn`: one warning per new lowest level; below
  `battery_critical` while flying: land;
- deadman: when the last controller (or the router) goes while flying,
  hover at once and land after `grace_s` unless it returns;
- idle: flying, no controller and no command for `idle_limit_s`: hover,
  then land after `grace_s` unless a command or a controller arrives;
- keepalive: after `keepalive_s` without a datagram, a harmless command
  keeps the drone's own 15 s watchdog from landing it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

from common import codec, sdk
from common.models import Command

LinkState = Literal["connecting", "up", "lost"]

# Height (cm, SDK `h`) above which the state says the drone is in the air.
FLYING_H_CM = 10
URGENT = ("land", "stop")
DRIVER = "driver"


@dataclass(frozen=True)
class Limits:
    """The safety parameters (the driver's config section builds one)."""

    pacing_s: float = 0.1
    tries: int = 3
    timeout_short_s: float = 1.0  # reads and simple commands
    timeout_takeoff_land_s: float = 10.0
    timeout_move_s: float = 5.0  # base time of a move, plus its distance at the current speed
    move_speed_cm_s: float = 50.0  # speed assumed for move timeouts until `speed x` is answered
    rotate_deg_s: float = 30.0
    throw_window_s: float = 5.0  # `throwfly` waits this long for the throw before its take-off
    pad_reach_cm: float = 150.0  # how far from a pad the drone may be when it flies in the pad's frame
    allow_network_change: bool = False
    queue_max: int = 32
    battery_warn: int = 10
    battery_critical: int = 5
    grace_s: float = 5.0
    idle_limit_s: float = 60.0
    keepalive_s: float = 5.0
    keepalive_cmd: str = "battery?"
    land_repeat_s: float = 1.0
    gone_s: float = 20.0
    connect_retry_s: float = 1.0
    land_wait_s: float = 10.0


@dataclass(frozen=True)
class Send:
    """A datagram for the drone."""

    text: str


@dataclass(frozen=True)
class Note:
    """An event for tello/<id>/events (the edge adds id and time)."""

    type: str
    cmd: str | None = None
    reason: str | None = None
    reply: str | None = None
    token: str | int | None = None
    source: str | None = None
    action: str | None = None
    rtt_ms: float | None = None
    attempt: int | None = None
    level: int | None = None
    state: str | None = None


Action = Send | Note


@dataclass(frozen=True)
class Status:
    link: LinkState
    queue: int
    battery: int | None
    flying: bool
    last_cmd: str | None
    last_reply: str | None
    controllers: tuple[str, ...]
    rejected: int
    retried: int
    failed: int
    last_state: float | None  # monotonic time of the last state frame
    failsafe: str | None


@dataclass
class Job:
    """One command on its way to the drone."""

    name: str
    args: tuple[int | str, ...]
    token: str | int | None = None
    source: str | None = None
    timeout: float = 1.0
    attempt: int = 0
    last_sent: float = 0.0
    deadline: float = math.inf
    resend: bool = False

    @property
    def text(self) -> str:
        return sdk.to_text(self.name, self.args)

    @property
    def spec(self) -> sdk.CommandSpec:
        return sdk.COMMANDS[self.name]

    @property
    def answered(self) -> bool:
        return self.spec.reply is not sdk.Reply.NONE

    @property
    def internal(self) -> bool:
        return self.source == DRIVER


def _matches(job: Job, reply: str) -> bool:
    """Whether `reply` can be the answer to `job` (a value for a read, `ok` for the rest)."""
    word = reply.lower()
    if word.startswith("error"):
        return True
    if job.spec.reply is sdk.Reply.VALUE:
        return word != "ok"
    return word == "ok" or word.startswith("ok,")  # `ap`: "OK,drone will reboot in 3s"


def _pad_not_seen(reply: str) -> bool:
    """The SDK's answer to a pad command whose pad the drone does not see ("Error. Not valid marker")."""
    return "marker" in reply.lower()


def driver_job(text: str) -> Job:
    words = text.split()
    return Job(words[0], sdk.parse_args_text(words[0], words[1:]), source=DRIVER)


@dataclass
class DroneSafety:
    limits: Limits
    link: LinkState = "connecting"
    flying: bool = False
    battery: int | None = None
    queue: deque[Job] = field(default_factory=deque)
    rc: Job | None = None
    urgent: Job | None = None
    inflight: Job | None = None
    # A command whose answer was late and that must not be repeated: the probe decides how it is reported.
    unanswered: Job | None = None
    last_send: float = -math.inf
    last_was_rc: bool = False  # a queued command gets every other slot of a continuous rc stream
    last_rx: float = -math.inf
    last_state: float | None = None
    last_h: int = 0
    last_activity: float = 0.0
    speed_cm_s: float = 0.0
    lowest_warned: int | None = None
    controllers: frozenset[str] = frozenset()
    had_controller: bool = False
    router_up: bool = True
    deadman_since: float | None = None
    deadman_reason: str = ""
    idle_since: float | None = None
    failsafe: str | None = None
    land_again_at: float = math.inf
    next_connect: float = -math.inf
    next_lost_land: float = -math.inf
    stopping_since: float | None = None
    last_cmd: str | None = None
    last_reply: str | None = None
    rejected: int = 0
    retried: int = 0
    failed: int = 0

    def __post_init__(self) -> None:
        self.speed_cm_s = self.limits.move_speed_cm_s

    # ---- inputs ------------------------------------------------------------

    def reject(
        self, reason: str, cmd: str | None = None, token: str | int | None = None, source: str | None = None
    ) -> list[Action]:
        """A command that never reaches the drone (bad payload, policy, full queue)."""
        self.rejected += 1
        return [Note("rejected", cmd=cmd, reason=reason, token=token, source=source)]

    def submit_payload(self, payload: bytes, now: float) -> list[Action]:
        """A raw payload from tello/<id>/cmd: msgpack map, JSON object or SDK text."""
        decoded = codec.decode_command(payload)
        if isinstance(decoded, codec.Rejection):
            return self.reject(decoded.reason, token=decoded.token, source=decoded.source)
        return self.submit(decoded, now)

    def submit(self, command: Command, now: float) -> list[Action]:
        """A validated command from a client."""
        name = command.cmd
        text = command.sdk_text()
        refusal = self._refusal(name)
        if refusal is not None:
            return self.reject(refusal, text, command.token, command.source)
        job = Job(name, command.args, command.token, command.source, self._timeout(name, command.args))
        out: list[Action] = [Note("accepted", cmd=text, token=job.token, source=job.source)]
        self.last_activity = now
        self._cancel_idle("command received", out)
        if name == "emergency":
            self._emergency(job, now, out)
        elif name in URGENT:
            self._make_urgent(job, out)
        elif name == "rc":
            if self.rc is not None:
                self._fail(self.rc, "replaced by a newer rc", out)
            self.rc = job
        else:
            self.queue.append(job)
        if name != "emergency":
            self._dispatch(now, out)  # out at once when its pacing slot is free, not at the next tick
        return out

    def _refusal(self, name: str) -> str | None:
        if name in sdk.NETWORK_COMMANDS and not self.limits.allow_network_change:
            return (
                f"{name} is not forwarded: it changes the drone's network and cuts the link"
                " (start the driver with --allow-network-change to allow it)"
            )
        if name in ("emergency", "land"):
            return None
        if self.stopping_since is not None:
            return "driver is stopping"
        if self.failsafe is not None:
            return f"fail-safe landing in progress ({self.failsafe})"
        if self.link == "lost":
            return "link lost"
        if name in ("reboot", "ap") and self.flying:
            return f"{name} restarts the drone: not while it flies"
        if name == "takeoff" and self.battery is not None and self.battery < self.limits.battery_critical:
            return f"battery critical ({self.battery} %): no takeoff"
        if name not in URGENT and name != "rc" and len(self.queue) >= self.limits.queue_max:
            return f"queue full ({self.limits.queue_max} commands waiting)"
        return None

    def on_reply(self, text: str, now: float) -> list[Action]:
        """A datagram from the drone's command port."""
        self.last_rx = now
        reply = text.strip()
        self.last_reply = reply
        out: list[Action] = []
        if self.link == "lost":
            self.link = "up"
            out.append(Note("link", state="up", reason="drone answers again"))
            if self.flying and self.failsafe is not None:
                self.land_again_at = now
        job = self.inflight
        if job is None or not _matches(job, reply):
            return out  # a late answer to a superseded command
        self.inflight = None
        self._give_up("the link is up", out)  # a reply while probing is the probe's: the drone hears us
        out.append(
            Note(
                "answered",
                cmd=job.text,
                reply=reply,
                token=job.token,
                source=job.source,
                rtt_ms=round((now - job.last_sent) * 1000.0, 1),
                attempt=job.attempt,
            )
        )
        error = reply.lower().startswith("error")
        if job.name == "command":
            if not error and self.link == "connecting":
                self.link = "up"
                out.append(Note("link", state="up", reason="drone answered command"))
            return out
        if error:
            self._fail(job, f"drone answered {reply!r}", out)
            if job.name == "takeoff":
                self.flying = self.last_h > FLYING_H_CM  # `error already flying` keeps it in the air
            elif job.spec.moves and self.flying and not _pad_not_seen(reply):
                if job.name == "land":
                    if self.failsafe is None:
                        self.failsafe = "error answer to land"
                        out.append(Note("failsafe", action="land", reason=self.failsafe))
                    self.land_again_at = now + self.limits.land_repeat_s
                else:
                    self._failsafe_land(f"error answer to {job.text}", out)
            return out
        if job.name == "takeoff":
            self.flying = True
            self.last_activity = now
        elif job.name == "land":
            self._on_ground()
        elif job.name == "speed":
            self.speed_cm_s = float(job.args[0])
        elif job.name == "battery?":
            try:
                level = int(float(reply))
            except (ValueError, OverflowError):
                level = -1
            if 0 <= level <= 100:
                out.extend(self._battery(level))
        return out

    def on_state(self, bat: int, h: int, now: float) -> list[Action]:
        """A state frame from the drone: battery and height."""
        self.last_rx = now
        self.last_state = now
        self.last_h = h
        out: list[Action] = []
        taking_off = self.inflight is not None and self.inflight.name == "takeoff"
        if not taking_off:
            airborne = h > FLYING_H_CM
            if airborne and not self.flying:
                self.flying = True
                self.last_activity = now
            elif not airborne and self.flying:
                self._on_ground()
        out.extend(self._battery(bat))
        return out

    def set_controllers(self, names: frozenset[str], now: float) -> list[Action]:
        """The controller tokens currently alive (tello/<id>/alive/control/*)."""
        out: list[Action] = []
        for name in sorted(names - self.controllers):
            out.append(Note("controller", reason=f"joined {name}", source=name))
        for name in sorted(self.controllers - names):
            out.append(Note("controller", reason=f"left {name}", source=name))
        self.controllers = names
        if names:
            self.had_controller = True
            self._cancel_idle("controller present", out)
        elif not self.flying:
            self.had_controller = False
        self.last_activity = now
        self._deadman(now, out)
        return out

    def set_router(self, up: bool, now: float) -> list[Action]:
        """Router loss counts as losing every controller."""
        if up == self.router_up:
            return []
        self.router_up = up
        if not up and self.deadman_since is not None:
            self.deadman_reason = "router lost"  # the tokens vanished first, the router was the cause
        out: list[Action] = [Note("controller", reason="router back" if up else "router lost")]
        self._deadman(now, out)
        return out

    def begin_stop(self, now: float) -> list[Action]:
        """The driver was told to stop: land first if flying."""
        if self.stopping_since is not None:
            return []
        self.stopping_since = now
        out: list[Action] = []
        self._flush("driver stopping", out)
        if self.flying:
            self._failsafe_land("driver stopping", out)
        return out

    def stop_done(self, now: float) -> bool:
        """True when the driver may close: on the ground, or the bounded wait is over."""
        if self.stopping_since is None:
            return False
        return not self.flying or now - self.stopping_since >= self.limits.land_wait_s

    # ---- time --------------------------------------------------------------

    def tick(self, now: float) -> list[Action]:
        out: list[Action] = []
        self._timers(now, out)
        self._dispatch(now, out)
        return out

    def _timers(self, now: float, out: list[Action]) -> None:
        self._deadman(now, out)
        job = self.inflight
        if job is not None and not job.resend and now >= job.deadline:
            if job.name == "command" and self.link != "up":
                self.inflight = None  # connecting: `command` is re-sent until answered
            elif not job.spec.repeatable:
                self.inflight = None
                self.unanswered = job  # _dispatch sends the probe next
            elif job.attempt < self.limits.tries:
                job.resend = True
            else:
                self.inflight = None
                self._fail(job, f"no answer after {job.attempt} tries", out)
                self._give_up("the link is lost", out)
                self._link_lost(now, out)
        if self.deadman_since is not None and now - self.deadman_since >= self.limits.grace_s:
            self.deadman_since = None
            self._failsafe_land(f"{self.deadman_reason} for {self.limits.grace_s:g} s", out)
        if self.idle_since is not None and now - self.idle_since >= self.limits.grace_s:
            self.idle_since = None
            self._failsafe_land(f"idle for {self.limits.idle_limit_s:g} s", out)
        if (
            self.flying
            and not self.controllers
            and self.idle_since is None
            and self.deadman_since is None
            and self.failsafe is None
            and now - self.last_activity >= self.limits.idle_limit_s
        ):
            self.idle_since = now
            out.append(
                Note(
                    "failsafe",
                    action="hover",
                    reason=f"no controller and no command for {self.limits.idle_limit_s:g} s",
                )
            )
            self._hover(out)
        if (
            self.failsafe is not None
            and self.flying
            and self.link == "up"
            and now >= self.land_again_at
            and self.urgent is None
            and (self.inflight is None or self.inflight.name != "land")
        ):
            self.land_again_at = math.inf
            self.urgent = driver_job("land")
            self.urgent.timeout = self.limits.timeout_takeoff_land_s

    def _dispatch(self, now: float, out: list[Action]) -> None:
        if now - self.last_send < self.limits.pacing_s - 1e-9:
            return
        if self.link == "lost":
            self._lost_dispatch(now, out)
            return
        if self.urgent is not None:
            job, self.urgent = self.urgent, None
            if self.inflight is not None:
                self._fail(self.inflight, f"superseded by {job.name}", out)
            self._give_up(f"superseded by {job.name}", out)
            self._send(job, now, out)
            return
        job = self.inflight
        if job is not None and job.resend:
            job.resend = False
            self.retried += 1
            out.append(
                Note("retried", cmd=job.text, token=job.token, source=job.source, attempt=job.attempt + 1)
            )
            self._send(job, now, out)
            return
        if self.unanswered is not None and job is None:
            self._send(self._probe(), now, out)
            return
        if self.link == "connecting":
            if self.inflight is None and now >= self.next_connect:
                self.next_connect = now + self.limits.connect_retry_s
                job = driver_job("command")
                job.timeout = self.limits.connect_retry_s
                self._send(job, now, out)
            return
        queue_ready = self.inflight is None and bool(self.queue)
        if self.rc is not None and not (queue_ready and self.last_was_rc):
            job, self.rc = self.rc, None
            self._send(job, now, out)
            return
        if queue_ready:
            self._send(self.queue.popleft(), now, out)
            return
        if self.inflight is None and now - self.last_send >= self.limits.keepalive_s:
            job = driver_job(self.limits.keepalive_cmd)
            job.timeout = self.limits.timeout_short_s
            self._send(job, now, out)

    def _probe(self) -> Job:
        """The keepalive read, or `battery?` when the keepalive is `rc` (never answered, so it cannot probe)."""
        job = driver_job(self.limits.keepalive_cmd)
        if not (job.answered and job.spec.repeatable):
            job = driver_job("battery?")
        job.timeout = self.limits.timeout_short_s
        return job

    def _give_up(self, verdict: str, out: list[Action]) -> None:
        """Report the unanswered command: sending it again could fly it twice, so its outcome stays unknown."""
        job, self.unanswered = self.unanswered, None
        if job is None:
            return
        reason = f"no answer within {job.timeout:.1f} s; not repeated, outcome unknown ({verdict})"
        self._fail(job, reason, out)

    def _lost_dispatch(self, now: float, out: list[Action]) -> None:
        """Link lost: land (fire and forget) while flying and not gone, else try to reconnect."""
        gone = now - self.last_rx >= self.limits.gone_s
        if self.flying and not gone:
            if now >= self.next_lost_land:
                self.next_lost_land = now + self.limits.land_repeat_s
                self._fire("land", now, out)
        elif now >= self.next_connect:
            self.next_connect = now + self.limits.connect_retry_s
            self._fire("command", now, out)

    def _fire(self, text: str, now: float, out: list[Action]) -> None:
        self.last_send = now
        self.last_cmd = text
        out.append(Send(text))
        out.append(Note("sent", cmd=text, source=DRIVER, attempt=1))

    def _send(self, job: Job, now: float, out: list[Action]) -> None:
        job.attempt += 1
        job.last_sent = now
        self.last_send = now
        self.last_was_rc = job.name == "rc"
        self.last_cmd = job.text
        out.append(Send(job.text))
        out.append(Note("sent", cmd=job.text, token=job.token, source=job.source, attempt=job.attempt))
        if job.name == "takeoff":
            self.flying = True
        if job.answered:
            job.deadline = now + job.timeout
            self.inflight = job

    # ---- decisions ---------------------------------------------------------

    def _emergency(self, job: Job, now: float, out: list[Action]) -> None:
        """Sent at once, bypassing pacing: the motors stop, the drone falls."""
        self._flush("superseded by emergency", out)
        if self.inflight is not None:
            self._fail(self.inflight, "superseded by emergency", out)
            self.inflight = None
        self._give_up("superseded by emergency", out)
        self.urgent = None
        self._send(job, now, out)
        self._on_ground()

    def _make_urgent(self, job: Job, out: list[Action]) -> None:
        self._flush(f"superseded by {job.name}", out)
        if self.urgent is not None:
            if self.urgent.name == "land" and job.name == "stop":
                self._fail(job, "superseded by land", out)
                return
            self._fail(self.urgent, f"superseded by {job.name}", out)
        self.urgent = job

    def _hover(self, out: list[Action]) -> None:
        if any(job is not None and job.name == "land" for job in (self.urgent, self.inflight)):
            return  # a landing under way is safer than a hover; the grace timer still backs it up
        job = driver_job("stop")
        job.timeout = self.limits.timeout_short_s
        self._make_urgent(job, out)

    def _failsafe_land(self, reason: str, out: list[Action]) -> None:
        if self.failsafe is not None or not self.flying:
            return
        self.failsafe = reason
        self.deadman_since = None
        self.idle_since = None
        out.append(Note("failsafe", action="land", reason=reason))
        if self.link == "lost":
            return  # the lost-link loop is landing already
        job = driver_job("land")
        job.timeout = self.limits.timeout_takeoff_land_s
        self._make_urgent(job, out)

    def _link_lost(self, now: float, out: list[Action]) -> None:
        self.link = "lost"
        out.append(Note("link", state="lost", reason="link_lost"))
        self._flush("link lost", out)
        self.urgent = None
        self.next_lost_land = now
        self.next_connect = now
        if self.flying:
            self.failsafe = None
            self._failsafe_land("link_lost", out)

    def _deadman(self, now: float, out: list[Action]) -> None:
        lacking = self.flying and (not self.router_up or (self.had_controller and not self.controllers))
        if lacking and self.deadman_since is None and self.failsafe is None:
            self.deadman_since = now
            self.deadman_reason = "router lost" if not self.router_up else "controller lost"
            self.idle_since = None
            out.append(Note("failsafe", action="hover", reason=self.deadman_reason))
            self._hover(out)
        elif not lacking and self.deadman_since is not None:
            self.deadman_since = None
            out.append(
                Note(
                    "failsafe",
                    action="cancel",
                    reason="router back"
                    if self.router_up and not self.controllers
                    else "controller returned",
                )
            )

    def _cancel_idle(self, reason: str, out: list[Action]) -> None:
        if self.idle_since is not None:
            self.idle_since = None
            out.append(Note("failsafe", action="cancel", reason=reason))

    def _battery(self, level: int) -> list[Action]:
        self.battery = level
        out: list[Action] = []
        if level < self.limits.battery_warn and (self.lowest_warned is None or level < self.lowest_warned):
            self.lowest_warned = level
            critical = level < self.limits.battery_critical
            out.append(Note("battery", level=level, reason="critical" if critical else "low"))
        if self.flying and level < self.limits.battery_critical:
            self._failsafe_land(f"battery critical ({level} %)", out)
        return out

    def _on_ground(self) -> None:
        self.flying = False
        self.failsafe = None
        self.deadman_since = None
        self.idle_since = None
        self.land_again_at = math.inf
        self.had_controller = bool(self.controllers)

    def _flush(self, reason: str, out: list[Action]) -> None:
        while self.queue:
            self._fail(self.queue.popleft(), reason, out)
        if self.rc is not None:
            self._fail(self.rc, reason, out)
            self.rc = None

    def _fail(self, job: Job, reason: str, out: list[Action]) -> None:
        if not job.internal:
            self.failed += 1
        out.append(Note("failed", cmd=job.text, reason=reason, token=job.token, source=job.source))

    def _timeout(self, name: str, args: tuple[int | str, ...]) -> float:
        lim = self.limits
        if name in ("takeoff", "land"):
            return lim.timeout_takeoff_land_s
        if name == "throwfly":
            return lim.timeout_takeoff_land_s + lim.throw_window_s
        # In a pad's frame the start is anywhere the pad can be seen from: up to pad_reach_cm further.
        reach = lim.pad_reach_cm if sdk.pad_of(name, args) is not None else 0.0
        if name in ("up", "down", "left", "right", "forward", "back"):
            return lim.timeout_move_s + float(args[0]) / self.speed_cm_s
        if name in ("cw", "ccw"):
            return lim.timeout_move_s + float(args[0]) / lim.rotate_deg_s
        if name == "flip":
            return lim.timeout_move_s
        if name == "go":
            x, y, z, speed = (float(a) for a in args[:4])
            return lim.timeout_move_s + (math.hypot(x, y, z) + reach) / speed
        if name == "curve":
            p1 = [float(a) for a in args[0:3]]
            p2 = [float(a) for a in args[3:6]]
            length = math.hypot(*p1) + math.dist(p1, p2) + reach
            return lim.timeout_move_s + 2.0 * length / float(args[6])
        if name == "jump":
            x, y, z, speed = (float(a) for a in args[:4])
            # fly to the point, then over mid2 (seen from there: within reach), then turn up to a full circle
            return lim.timeout_move_s + (math.hypot(x, y, z) + 2.0 * reach) / speed + 360.0 / lim.rotate_deg_s
        return lim.timeout_short_s

    # ---- status ------------------------------------------------------------

    def status(self) -> Status:
        return Status(
            link=self.link,
            queue=len(self.queue) + (self.rc is not None) + (self.urgent is not None),
            battery=self.battery,
            flying=self.flying,
            last_cmd=self.last_cmd,
            last_reply=self.last_reply,
            controllers=tuple(sorted(self.controllers)),
            rejected=self.rejected,
            retried=self.retried,
            failed=self.failed,
            last_state=self.last_state,
            failsafe=self.failsafe,
        )
