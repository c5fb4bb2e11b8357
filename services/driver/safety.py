"""The driver's safety core for one drone: what is sent when, and when the drone must land.

Theory of operation
-------------------
Pure: no sockets, no Zenoh, no clock of its own. The edge feeds the core
what happened (a command, a reply, a state frame, the controllers, the
router) with the monotonic time `now`, calls `tick(now)` about every 10 ms,
and executes the actions returned: `Send` a datagram, publish an `Event` on
tello/<id>/events. Every rule below is stated once here and kept in one
module (docs/design.md, "Safety rules of the driver"):

Pacing and the queue (scheduler.py)
- at most one datagram per `pacing_s`; `emergency` goes out at once;
- one answered command in flight, the rest wait in order (`queue_max`);
  `land`, `stop` and `emergency` jump the queue, discard it and supersede
  the command in flight (the drone never answers an interrupted move);
- `rc` is latest-wins and is sent even while a long move is in flight; under
  a continuous rc stream a queued command gets every other slot;
- each kind of command has its timeout (common/timeouts.py), worked out when it
  is sent, at the speed then in force;

Which commands are re-sent, and why (scheduler.py)
- only a command harmless to repeat (`sdk.CommandSpec.repeatable`: `command`,
  reads, `speed`, `stop`, `land`, `emergency`, `streamon`/`streamoff`) is
  re-sent when its answer is late, `tries` sends in all. Any other (a move,
  `takeoff`) is sent once: UDP loses the drone's `ok` as often as the
  command, and a second `forward 500` would fly 5 m more.

Probes (scheduler.py)
- when a command that is not repeated is late, the keepalive read (`battery?`
  when the keepalive is `rc`, never answered) probes the link, `tries` sends:
  answered, the command is `failed` (not repeated, outcome unknown) and the
  queue goes on; a late `ok` of the move is not the probe's answer;
- the drone may still be flying a move given up on, and its `ok` may come
  after the next command went out: within twice its timeout, one `ok` that
  comes sooner than the next move can have been flown (half its distance over
  its speed; jobs.soonest_answer_s) is taken as the late one, not the move's;
- after the last send of a repeatable command or probe without answer the
  link is lost: the queue is discarded, `land` is fired every
  `land_repeat_s` while the drone flies and was heard within `gone_s`, then
  `command` every `connect_retry_s` until it answers.

Admission (this module)
- `wifi` and `ap` change how the drone is reached: refused unless
  `allow_network_change`; `reboot` and `ap` restart the drone: refused while
  it flies.

The fail-safe ladder (failsafe.py): hover (`stop`), then land
- deadman: once a controller was seen in a flight, losing the last one (or
  the router) hovers at once and lands after `grace_s` unless it returns;
- idle: flying, no controller and no command for `idle_limit_s` (counted
  from the end of the last client command in flight or waiting, not from its
  arrival): hover, then land after `grace_s` unless a command or a controller
  arrives;
- an `error` answer to a flight command while flying lands, except the
  mission-pad answer "Not valid marker" (the drone did not see the pad and
  hovers where it is); an `error` to `land` is followed by another `land`
  after `land_repeat_s`;
- battery: one warning per new lowest level below `battery_warn`; below
  `battery_critical` while flying: land; no takeoff below it;
- during a fail-safe landing or a stop only `land` and `emergency` are
  accepted; while the link is lost only `emergency` (a `land` is rejected
  at once: the driver already fires its own); on stop a flying drone lands
  first (at most `land_wait_s`);
- keepalive: after `keepalive_s` without a datagram, a harmless command
  keeps the drone's own 15 s watchdog from landing it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from common import codec, sdk
from common.models import Command, DriverStatus, Event
from common.outcome import LINK_LOST
from services.driver.failsafe import FailSafes
from services.driver.jobs import Events, Job
from services.driver.limits import Limits
from services.driver.scheduler import Action, Scheduler, Send

__all__ = ["Action", "DroneSafety", "Event", "Limits", "Send"]

URGENT = ("land", "stop")


class DroneSafety:
    """One drone's core: admission of commands, the scheduler, the fail-safes, and its status."""

    def __init__(self, limits: Limits, drone_id: str, clock: Callable[[], float] = time.time):
        self.limits = limits
        self.ev = Events(drone_id, clock)
        self.sched = Scheduler(limits, self.ev)
        self.fs = FailSafes(limits, self.ev, self.sched)
        self.rejected = 0
        self.last_state: float | None = None

    # ---- inputs ------------------------------------------------------------

    def reject(
        self, reason: str, cmd: str | None = None, token: str | int | None = None, source: str | None = None
    ) -> list[Action]:
        """A command that never reaches the drone (bad payload, policy, full queue)."""
        self.rejected += 1
        return [self.ev.of("rejected", cmd=cmd, reason=reason, token=token, source=source)]

    def submit_payload(self, payload: bytes, now: float) -> list[Action]:
        """A raw payload from tello/<id>/cmd: msgpack map, JSON object or SDK text."""
        return self.submit_decoded(codec.decode_command(payload), now)

    def submit_decoded(self, decoded: Command | codec.Rejection, now: float) -> list[Action]:
        """A payload as codec.decode_command read it: the command submitted, or its rejection."""
        if isinstance(decoded, codec.Rejection):
            return self.reject(decoded.reason, token=decoded.token, source=decoded.source)
        return self.submit(decoded, now)

    def submit(self, command: Command, now: float) -> list[Action]:
        """A validated command from a client."""
        name = command.cmd
        refusal = self._refusal(name)
        if refusal is not None:
            return self.reject(refusal, command.sdk_text(), command.token, command.source)
        job = Job(command, queued_at=now)
        out: list[Action] = [self.ev.of("accepted", job)]
        self.fs.command_received(now, out)
        if name == "emergency":
            self.sched.emergency(job, now, out)
            self.fs.on_ground()
            return out
        if name in URGENT:
            self.sched.make_urgent(job, out)
        else:
            self.sched.enqueue(job, out)
        self._dispatch(now, out)  # out at once when its pacing slot is free, not at the next tick
        return out

    def _refusal(self, name: str) -> str | None:
        if name in sdk.NETWORK_COMMANDS and not self.limits.allow_network_change:
            return (
                f"{name} is not forwarded: it changes the drone's network and cuts the link"
                " (start the driver with --allow-network-change to allow it)"
            )
        if name == "land" and self.sched.link == "lost":
            # It could not go out, and the driver already fires `land` while the drone flies.
            return (
                f"{LINK_LOST}: the driver lands the drone itself (land every {self.limits.land_repeat_s:g} s)"
            )
        if name in ("emergency", "land"):
            return None
        if self.fs.stopping_since is not None:
            return "driver is stopping"
        if self.fs.failsafe is not None:
            return f"fail-safe landing in progress ({self.fs.failsafe})"
        if self.sched.link == "lost":
            return LINK_LOST
        if name in ("reboot", "ap") and self.fs.flying:
            return f"{name} restarts the drone: not while it flies"
        battery = self.fs.battery
        if name == "takeoff" and battery is not None and battery < self.limits.battery_critical:
            return f"battery critical ({battery} %): no takeoff"
        if name not in URGENT and name != "rc" and len(self.sched.queue) >= self.limits.queue_max:
            return f"queue full ({self.limits.queue_max} commands waiting)"
        return None

    def on_reply(self, text: str, now: float) -> list[Action]:
        """A datagram from the drone's command port."""
        reply = text.strip()
        out: list[Action] = []
        was_lost = self.sched.link == "lost"
        job = self.sched.answer(reply, now, out)
        if was_lost and self.fs.flying and self.fs.failsafe is not None:
            self.fs.land_again_at = now
        if job is None or job.name == "command":
            return out
        if reply.lower().startswith("error"):
            self.sched.fail(job, f"drone answered {reply!r}", out)
            self.fs.on_error_answer(job, reply, now, out)
        elif job.name == "takeoff":
            self.fs.flying = True
            self.fs.last_activity = now
        elif job.name == "land":
            self.fs.on_ground()
        elif job.name == "speed":
            self.sched.speed_cm_s = float(job.command.args[0])
        elif job.name == "battery?":
            try:
                level = int(float(reply))
            except (ValueError, OverflowError):
                level = -1
            if 0 <= level <= 100:
                self.fs.on_battery(level, out)
        return out

    def on_state(self, bat: int, h: int, now: float) -> list[Action]:
        """A state frame from the drone: battery and height."""
        self.sched.last_rx = now
        self.last_state = now
        out: list[Action] = []
        self.fs.on_state(bat, h, now, out)
        return out

    def set_controllers(self, names: frozenset[str], now: float) -> list[Action]:
        """The controller tokens currently alive (tello/<id>/alive/control/*)."""
        out: list[Action] = []
        self.fs.set_controllers(names, now, out)
        return out

    def set_router(self, up: bool, now: float) -> list[Action]:
        """Router loss counts as losing every controller."""
        out: list[Action] = []
        self.fs.set_router(up, now, out)
        return out

    def begin_stop(self, now: float) -> list[Action]:
        """The driver was told to stop: land first if flying."""
        out: list[Action] = []
        if self.fs.stopping_since is None:
            self.fs.begin_stop(now, out)
        return out

    def stop_done(self, now: float) -> bool:
        """True when the driver may close: on the ground, or the bounded wait is over."""
        return self.fs.stop_done(now)

    # ---- time --------------------------------------------------------------

    def tick(self, now: float) -> list[Action]:
        out: list[Action] = []
        self.fs.deadman(now, out)
        if self.sched.expire(now, out):
            self.fs.on_link_lost(out)
        self.fs.timers(now, out)
        self._dispatch(now, out)
        return out

    def _dispatch(self, now: float, out: list[Action]) -> None:
        sent = self.sched.dispatch(now, self.fs.flying, out)
        if sent is not None and sent.name == "takeoff":
            self.fs.flying = True

    # ---- status ------------------------------------------------------------

    def status(self, now: float) -> DriverStatus:
        """What the core knows of tello/<id>/driver/status; the edge adds its sockets' counts."""
        s, fs = self.sched, self.fs
        return DriverStatus(
            id=self.ev.drone_id,
            t=self.ev.clock(),
            link=s.link,
            state_age=None if self.last_state is None else round(now - self.last_state, 3),
            queue=s.waiting,
            battery=fs.battery,
            flying=fs.flying,
            last_cmd=s.last_cmd,
            last_reply=s.last_reply,
            controllers=tuple(sorted(fs.controllers)),
            rejected=self.rejected,
            retried=s.retried,
            failed=s.failed,
            failsafe=fs.failsafe,
        )
