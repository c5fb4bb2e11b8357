"""The fail-safes of one drone: whether it flies, its battery, the deadman, idle, and the landing ladder.

The rules are stated in services/driver/safety.py ("theory of operation").
A fail-safe acts through the scheduler only: a `stop` (hover) or a `land`
made urgent; the lost-link landing loop is the scheduler's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from services.driver.jobs import Events, Job, driver_job
from services.driver.limits import Limits
from services.driver.scheduler import Action, Scheduler

# Height (cm, SDK `h`) above which the state says the drone is in the air.
FLYING_H_CM = 10


def _pad_not_seen(reply: str) -> bool:
    """The SDK's answer to a pad command whose pad the drone does not see ("Error. Not valid marker")."""
    return "marker" in reply.lower()


@dataclass
class FailSafes:
    limits: Limits
    ev: Events
    sched: Scheduler
    flying: bool = False
    battery: int | None = None
    last_h: int = 0
    last_activity: float = 0.0
    lowest_warned: int | None = None
    controllers: frozenset[str] = frozenset()
    had_controller: bool = False
    router_up: bool = True
    deadman_since: float | None = None
    deadman_reason: str = ""
    idle_since: float | None = None
    failsafe: str | None = None  # the reason of the fail-safe landing under way
    land_again_at: float = math.inf
    stopping_since: float | None = None

    # ---- what the state and the drone's answers say ------------------------

    def on_state(self, bat: int, h: int, now: float, out: list[Action]) -> None:
        self.last_h = h
        inflight = self.sched.inflight
        if inflight is None or inflight.name != "takeoff":
            airborne = h > FLYING_H_CM
            if airborne and not self.flying:
                self.flying = True
                self.last_activity = now
            elif not airborne and self.flying:
                self.on_ground()
        self.on_battery(bat, out)

    def on_battery(self, level: int, out: list[Action]) -> None:
        self.battery = level
        if level < self.limits.battery_warn and (self.lowest_warned is None or level < self.lowest_warned):
            self.lowest_warned = level
            critical = level < self.limits.battery_critical
            out.append(self.ev.of("battery", level=level, reason="critical" if critical else "low"))
        if self.flying and level < self.limits.battery_critical:
            self.land(f"battery critical ({level} %)", out)

    def on_error_answer(self, job: Job, reply: str, now: float, out: list[Action]) -> None:
        """The drone answered `error` to `job`: a flight command refused while flying lands the drone."""
        if job.name == "takeoff":
            self.flying = self.last_h > FLYING_H_CM  # `error already flying` keeps it in the air
        elif job.command.spec.moves and self.flying and not _pad_not_seen(reply):
            if job.name == "land":
                if self.failsafe is None:
                    self.failsafe = "error answer to land"
                    out.append(self.ev.of("failsafe", action="land", reason=self.failsafe))
                self.land_again_at = now + self.limits.land_repeat_s
            else:
                self.land(f"error answer to {job.text}", out)

    def on_ground(self) -> None:
        self.flying = False
        self.failsafe = None
        self.deadman_since = None
        self.idle_since = None
        self.land_again_at = math.inf
        self.had_controller = bool(self.controllers)

    # ---- who controls the drone --------------------------------------------

    def set_controllers(self, names: frozenset[str], now: float, out: list[Action]) -> None:
        for name in sorted(names - self.controllers):
            out.append(self.ev.of("controller", reason=f"joined {name}", source=name))
        for name in sorted(self.controllers - names):
            out.append(self.ev.of("controller", reason=f"left {name}", source=name))
        self.controllers = names
        if names:
            self.had_controller = True
            self.cancel_idle("controller present", out)
        elif not self.flying:
            self.had_controller = False
        self.last_activity = now
        self.deadman(now, out)

    def set_router(self, up: bool, now: float, out: list[Action]) -> None:
        if up == self.router_up:
            return
        self.router_up = up
        if not up and self.deadman_since is not None:
            self.deadman_reason = "router lost"  # the tokens vanished first, the router was the cause
        out.append(self.ev.of("controller", reason="router back" if up else "router lost"))
        self.deadman(now, out)

    def command_received(self, now: float, out: list[Action]) -> None:
        self.last_activity = now
        self.cancel_idle("command received", out)

    # ---- the ladder --------------------------------------------------------

    def timers(self, now: float, out: list[Action]) -> None:
        if self.deadman_since is not None and now - self.deadman_since >= self.limits.grace_s:
            self.deadman_since = None
            self.land(f"{self.deadman_reason} for {self.limits.grace_s:g} s", out)
        if self.idle_since is not None and now - self.idle_since >= self.limits.grace_s:
            self.idle_since = None
            self.land(f"idle for {self.limits.idle_limit_s:g} s", out)
        if self.sched.working_for_a_client():
            self.last_activity = now  # idle counts from the end of the last command, not its arrival
        if (
            self.flying
            and not self.controllers
            and self.idle_since is None
            and self.deadman_since is None
            and self.failsafe is None
            and now - self.last_activity >= self.limits.idle_limit_s
        ):
            self.idle_since = now
            reason = f"no controller and no command for {self.limits.idle_limit_s:g} s"
            out.append(self.ev.of("failsafe", action="hover", reason=reason))
            self.hover(out)
        sched = self.sched
        if (
            self.failsafe is not None
            and self.flying
            and sched.link == "up"
            and now >= self.land_again_at
            and sched.urgent is None
            and (sched.inflight is None or sched.inflight.name != "land")
        ):
            self.land_again_at = math.inf
            sched.urgent = driver_job("land", self.limits.timeout_takeoff_land_s)

    def deadman(self, now: float, out: list[Action]) -> None:
        lacking = self.flying and (not self.router_up or (self.had_controller and not self.controllers))
        if lacking and self.deadman_since is None and self.failsafe is None:
            self.deadman_since = now
            self.deadman_reason = "router lost" if not self.router_up else "controller lost"
            self.idle_since = None
            out.append(self.ev.of("failsafe", action="hover", reason=self.deadman_reason))
            self.hover(out)
        elif not lacking and self.deadman_since is not None:
            self.deadman_since = None
            back = self.router_up and not self.controllers
            out.append(
                self.ev.of(
                    "failsafe", action="cancel", reason="router back" if back else "controller returned"
                )
            )

    def cancel_idle(self, reason: str, out: list[Action]) -> None:
        if self.idle_since is not None:
            self.idle_since = None
            out.append(self.ev.of("failsafe", action="cancel", reason=reason))

    def hover(self, out: list[Action]) -> None:
        if self.sched.landing():
            return  # a landing under way is safer than a hover; the grace timer still backs it up
        self.sched.make_urgent(driver_job("stop", self.limits.timeout_short_s), out)

    def land(self, reason: str, out: list[Action]) -> None:
        if self.failsafe is not None or not self.flying:
            return
        self.failsafe = reason
        self.deadman_since = None
        self.idle_since = None
        out.append(self.ev.of("failsafe", action="land", reason=reason))
        if self.sched.link == "lost":
            return  # the lost-link loop is landing already
        self.sched.make_urgent(driver_job("land", self.limits.timeout_takeoff_land_s), out)

    def on_link_lost(self, out: list[Action]) -> None:
        if self.flying:
            self.failsafe = None
            self.land("link_lost", out)

    def begin_stop(self, now: float, out: list[Action]) -> None:
        self.stopping_since = now
        self.sched.flush("driver stopping", out)
        if self.flying:
            self.land("driver stopping", out)

    def stop_done(self, now: float) -> bool:
        if self.stopping_since is None:
            return False
        return not self.flying or now - self.stopping_since >= self.limits.land_wait_s
