"""One simulated Tello's SDK state machine: commands in, replies out, clock injected.

It validates with common.sdk (the driver reads the same table), drives its
row of the shared Physics, answers a move when the move has finished, and
applies the drone's own safety rules (15 s no-command watchdog, landing on
an empty battery) and the injected faults. No sockets here: `handle` and
`update` return the replies for the UDP edge to send.
"""

from __future__ import annotations

import logging
import math
import random
from collections import deque
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np
from pydantic import Field

from common import addressing, paths, sdk
from common.config import Section
from common.models import FlightState, ReceivedCommand, SimFaults
from common.pads import PadPose
from services.sim.pads import PadDetector, PadFix
from services.sim.physics import OFF, Physics, wrap_deg
from services.sim.power import Power

log = logging.getLogger(__name__)

Addr = tuple[str, int]

ERROR = "error"
ERROR_BUSY = "error busy"
ERROR_NOT_FLYING = "error Motor stop"
ERROR_FLYING = "error already flying"
ERROR_BATTERY = "error low battery"
ERROR_NO_PAD = "Error. Not valid marker"  # the Mission Pad guide's answer when the pad is not seen
AP_REPLY = "OK,drone will reboot in 3s"  # a Tello EDU's answer to `ap`
HEARD_MAX = 256  # received commands kept for the next truth; no truth is taken while Zenoh is down


class DroneParams(Section):
    """One drone's SDK behaviour and safety rules; a part of the `[sim]` section (services.sim.config)."""

    takeoff_height: float = Field(default=0.8, gt=0.2, le=3.0)  # m
    climb_speed: float = 0.6  # m/s during take-off
    land_speed: float = 0.5  # m/s during landing
    default_speed_cms: int = 100
    rc_speed: float = Field(default=1.0, gt=0.0)  # m/s at full stick, forward/back and left/right
    rc_vertical: float = 0.8  # m/s at full stick, up/down
    rc_yaw_rate: float = Field(default=100.0, gt=0.0)  # deg/s at full stick
    watchdog_s: float = Field(default=15.0, gt=0.0)
    land_battery_pct: float = Field(default=1.0, ge=0.0, le=100.0)  # the drone lands by itself below this
    flip_s: float = 1.0
    state_port: int = Field(default=addressing.TELLO_STATE_PORT, ge=1, le=65535)  # where state goes
    video_port: int = Field(default=addressing.TELLO_VIDEO_PORT, ge=1, le=65535)  # where streamon sends
    sdk_version: str = "20"
    wifi_snr: int = 90


class SimReply(NamedTuple):  # a tuple: every reply makes one, and a frozen dataclass costs several times more
    text: str
    addr: Addr
    delay: float  # s from now


class TaskKind(Enum):
    TAKEOFF = "takeoff"
    LAND = "land"
    MOVE = "move"
    TURN = "turn"
    FLIP = "flip"


@dataclass
class Task:
    kind: TaskKind
    requester: Addr | None  # None: the drone's own decision (watchdog, battery)
    waypoints: list[np.ndarray] = field(default_factory=list)  # odometry-frame targets still to fly
    speed: float = 0.0  # m/s
    until: float = 0.0  # FLIP: when it ends
    # `jump`: once at the first point, find this pad, fly over it at height `over_z`, then turn to
    # `turn_to` (deg CCW, odometry heading); `over_yaw` is the asked yaw (deg clockwise from the rocket).
    find_pad: str | None = None
    over_z: float = 0.0
    over_yaw: float = 0.0
    turn_to: float | None = None


@dataclass(frozen=True)
class CollisionRecord:
    what: str
    speed: float  # m/s
    crashed: bool
    at: float  # the sim's clock


@dataclass
class FaultState:
    drop_replies: float = 0.0
    reply_delay_s: float = 0.0
    error_replies: bool = False
    state_stream: bool = True
    latency_s: float = 0.0
    link_cut: bool = False


_INTERRUPTS = ("stop", "land", "emergency")


class SimDrone:
    def __init__(
        self,
        drone_id: str,
        index: int,
        physics: Physics,
        power: Power,
        params: DroneParams,
        rng: random.Random,
        now: float,
        pads: PadDetector,
        edu: bool = False,
    ):
        self.id = drone_id
        self.i = index
        self.physics = physics
        self.power = power
        self.p = params
        self.rng = rng
        self.faults = FaultState()
        self.state_addr: Addr | None = None  # None: not in SDK mode (before `command`, after a reboot)
        self.joined_other_network = False  # after `ap`: it answers no more at this address
        self.video_on = False  # between `streamon` and `streamoff`
        self.motors_idle = False  # between `motoron` and `motoroff` (SDK 3.0), on the ground
        self.video_settings: dict[str, int | str] = {}  # setfps, setbitrate, setresolution, downvision
        self.edu = edu  # a Tello EDU: knows the mission-pad commands and sends the pad prefix
        self.pads = pads
        self.pad_detection = False  # between `mon` and `moff`
        self.pad_direction = 0  # `mdirection`: 0 downward, 1 forward, 2 both
        self.speed_cms = params.default_speed_cms
        self.last_cmd = now
        self.task: Task | None = None
        self.collision: CollisionRecord | None = None  # the last one since takeoff
        self.received = 0  # command datagrams taken in since start (the link not cut)
        # Since the last take_heard(): (seq, arrival, text), made models only when a truth takes them.
        self._heard: deque[tuple[int, float, str]] = deque(maxlen=HEARD_MAX)

    # ---- state ---------------------------------------------------------

    @property
    def flying(self) -> bool:
        """Motors on and in the air (a falling drone is not flying: it takes no commands)."""
        ph = self.physics
        return bool(ph.mode[self.i] != OFF and (ph.odo[self.i, 2] > 0.0 or self.task is not None))

    @property
    def video_addr(self) -> Addr | None:
        """Where the video goes: port `video_port` of the address that sent `command`."""
        return None if self.state_addr is None else (self.state_addr[0], self.p.video_port)

    @property
    def battery(self) -> float:
        return self.power.battery.item(self.i)

    def flight_state(self) -> FlightState:
        ph, i = self.physics, self.i
        x, y, z = ph.vel[i].tolist()
        return self.flight_state_of(
            bool(ph.mode[i] != OFF),
            float(ph.odo[i, 2]),
            float(ph.yaw[i]),
            (x, y, z),
            float(ph.yaw_rate_now[i]),
        )

    def flight_state_of(
        self, motors_on: bool, z: float, yaw: float, vel: tuple[float, float, float], yaw_rate: float
    ) -> FlightState:
        """The flight state from the drone's row of the physics (World.truths reads a slot's rows at once)."""
        if self.task is not None and self.task.kind is TaskKind.TAKEOFF:
            return FlightState.TAKING_OFF
        if self.task is not None and self.task.kind is TaskKind.LAND:
            return FlightState.LANDING
        if not motors_on:
            return FlightState.SINKING if z > 0.0 else FlightState.STANDBY
        # Plain floats: numpy's scalar arithmetic costs more than this whole rotation (once per truth).
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        vx, vy, up = vel
        forward, left = c * vx + s * vy, -s * vx + c * vy
        # Compare m/s with deg/s on the scale of typical commands (1 m/s ~ 100 deg/s).
        candidates = [
            (abs(forward), FlightState.MOVING_FORWARDS if forward > 0 else FlightState.MOVING_BACKWARDS),
            (abs(left), FlightState.MOVING_LEFT if left > 0 else FlightState.MOVING_RIGHT),
            (abs(up), FlightState.RISING if up > 0 else FlightState.SINKING),
            (abs(yaw_rate) / 100.0, FlightState.ROTATING_CCW if yaw_rate > 0 else FlightState.ROTATING_CW),
        ]
        size, state = max(candidates, key=lambda c: c[0])
        return state if size > 0.05 else FlightState.HOVERING

    def take_heard(self) -> tuple[ReceivedCommand, ...]:
        """The command datagrams received since the previous call (each truth carries its own)."""
        heard = tuple(ReceivedCommand(seq=seq, t=t, text=text) for seq, t, text in self._heard)
        self._heard.clear()
        return heard

    # ---- faults ----------------------------------------------------------

    def apply_faults(self, faults: SimFaults) -> None:
        """Merge a fault injection (None fields keep their value; `clear` resets first)."""
        if faults.clear:
            self.faults = FaultState()
            self.physics.wind[self.i] = 0.0
        for name in (
            "drop_replies",
            "reply_delay_s",
            "error_replies",
            "state_stream",
            "latency_s",
            "link_cut",
        ):
            value = getattr(faults, name)
            if value is not None:
                setattr(self.faults, name, value)
        if faults.drift is not None:
            self.physics.wind[self.i] = faults.drift
        if faults.battery is not None:
            self.power.set_battery(self.i, faults.battery)
        log.info("drone %s: faults now %s wind=%s", self.id, self.faults, self.physics.wind[self.i].tolist())

    # ---- commands ----------------------------------------------------------

    def handle(self, text: str, addr: Addr, now: float, arrived: float | None = None) -> list[SimReply]:
        """One command datagram's text from `addr`; returns the immediate replies.

        `arrived` (the kernel's receive time, else `now`) is what the truth reports as its arrival.
        """
        if self.faults.link_cut or self.joined_other_network:
            return []
        words = text.split()
        if not words:
            return []
        self.hear(text, now, arrived)
        name = words[0].lower()
        if self.state_addr is None and name != "command":
            log.info("drone %s: %r before `command` (not in SDK mode): ignored", self.id, text[:40])
            return []
        try:
            args = sdk.check_args(name, sdk.parse_args_text(name, words[1:]))
        except sdk.CommandError as exc:
            log.info("drone %s: %r -> error (%s)", self.id, text[:40], exc)
            return self._reply(ERROR, addr)
        spec = sdk.COMMANDS[name]
        if self.faults.error_replies and spec.moves:
            return self._reply(ERROR, addr) if spec.reply is not sdk.Reply.NONE else []
        if name == "rc":
            self._rc(args)
            return []
        if self.task is not None and name not in _INTERRUPTS:
            return self._reply(ERROR_BUSY, addr)
        if spec.moves:
            return self._motion(name, args, addr, now)
        return self._other(name, args, addr)

    def read(self, name: str, addr: Addr) -> list[SimReply]:
        """`handle`'s answer to a read (`battery?`: a command that sdk.COMMANDS answers with a value, no
        arguments) of a drone without a task, the short way, without recording the datagram: the
        caller sends the answer, then records it (`hear`), so that nothing waits before it leaves."""
        assert self.task is None, self.task
        if self.faults.link_cut or self.joined_other_network or self.state_addr is None:
            return []
        return self._reply(self._read(name), addr)

    def hear(self, text: str, now: float, arrived: float | None = None) -> None:
        """Record a command datagram: the watchdog's clock, and the truth's list of what came in."""
        self.last_cmd = now
        self.received += 1
        self._heard.append((self.received, now if arrived is None else arrived, text.strip()[:64]))

    def _rc(self, args: tuple[int | str, ...]) -> None:
        if self.task is not None or not self.flying:
            return
        a, b, c, d = (int(v) / 100.0 for v in args)
        p = self.p
        self.physics.fly_velocity(
            self.i, b * p.rc_speed, -a * p.rc_speed, c * p.rc_vertical, -d * p.rc_yaw_rate
        )

    def _motion(self, name: str, args: tuple[int | str, ...], addr: Addr, now: float) -> list[SimReply]:
        ph, i = self.physics, self.i
        if name in ("takeoff", "throwfly"):
            # throwfly: nobody throws a simulated drone, so it lifts off as if thrown at once.
            if self.flying or ph.odo[i, 2] > 0.0:
                return self._reply(ERROR_FLYING, addr)
            if self.battery < self.p.land_battery_pct:
                return self._reply(ERROR_BATTERY, addr)
            self.collision = None
            target = ph.odo[i].copy()
            target[2] = self.p.takeoff_height
            ph.go_to(i, target, self.p.climb_speed, floor=0.0)
            self.motors_idle = False
            self._start(Task(TaskKind.TAKEOFF, addr), name)
            return []
        if not self.flying:
            return self._reply(ERROR_NOT_FLYING, addr)
        if name == "stop":
            self._interrupt("stop")
            ph.hover(i)
            return self._reply("ok", addr)
        if name == "land":
            self._interrupt("land")
            self._land(addr)
            return []
        speed = self.speed_cms / 100.0
        spec = sdk.COMMANDS[name]
        if spec.direction is not None:
            d = int(args[0]) / 100.0
            forward, left, up = spec.direction
            ph.hover(i)
            ph.go_body(i, (d * forward, d * left, d * up), speed)
            self._start(Task(TaskKind.MOVE, addr, speed=speed), name)
        elif spec.turn:
            ph.hover(i)
            ph.turn(i, spec.turn * float(args[0]))
            self._start(Task(TaskKind.TURN, addr), name)
        elif name == "flip":
            ph.hover(i)
            self._start(Task(TaskKind.FLIP, addr, until=now + self.p.flip_s), name)
        elif sdk.pad_of(name, args) is not None:
            return self._pad_move(name, args, addr)
        else:
            ints = [int(v) for v in args]
            if name == "go":
                body = paths.go_waypoints(ints[0], ints[1], ints[2])
            else:
                body = paths.curve_waypoints((ints[0], ints[1], ints[2]), (ints[3], ints[4], ints[5]))
            speed = ints[-1] / 100.0
            start = ph.odo[i].copy()
            points = [start + ph.body_to_world(i, b) for b in body]
            ph.hover(i)
            self._start(Task(TaskKind.MOVE, addr, waypoints=points[1:], speed=speed), name)
            ph.go_to(i, points[0], speed)
        return []

    # ---- mission pads ----------------------------------------------------------

    @property
    def pad_fix(self) -> PadFix | None:
        """The nearest pad of the last detection, None with detection off or nothing seen."""
        visible = self.pads.visible if self.pad_detection else []
        return visible[0] if visible else None

    def _seen(self, mid: str) -> PadFix | None:
        """The last detection of pad `mid` (m-1, m-2: the pad found, the nearest: here both the nearest)."""
        if not self.pad_detection:
            return None
        if mid in ("m-1", "m-2"):
            return self.pad_fix
        return next((f for f in self.pads.visible if f.pad.id == mid), None)

    def _detect(self, now: float) -> None:
        if not self.pad_detection:
            return
        ph, i = self.physics, self.i
        x, y = (ph.odo[i, :2] + ph.offset[i]).tolist()
        z = float(ph.odo[i, 2])
        self.pads.see(x, y, z, float(ph.yaw[i]), self.pad_direction, now)

    def _odo_point(self, fix: PadFix, x_cm: float, y_cm: float, z_cm: float) -> np.ndarray:
        """A point of the pad's frame (cm) in the drone's odometry: the fix tells how far odometry is off."""
        ph, i = self.physics, self.i
        here = fix.world()
        there = fix.pad.to_world(PadPose(x_cm / 100.0, y_cm / 100.0, 0.0))
        shift = ph.odo[i, :2] - np.array([here.x, here.y])
        return np.array([there.x + shift[0], there.y + shift[1], z_cm / 100.0])

    def _pad_move(self, name: str, args: tuple[int | str, ...], addr: Addr) -> list[SimReply]:
        """`go`/`curve` in a pad's frame, `jump`: hover with an error when the pad is not seen."""
        fix = self._seen(str(sdk.pad_of(name, args)))
        if fix is None:
            return self._reply(ERROR_NO_PAD, addr)
        ph, i = self.physics, self.i
        c = [int(v) for v in args if isinstance(v, int)]
        start = ph.odo[i].copy()
        if name == "curve":
            a = self._odo_point(fix, c[0], c[1], c[2]) - start
            b = self._odo_point(fix, c[3], c[4], c[5]) - start
            r = sdk.arc_radius_cm((0.0, 0.0, 0.0), tuple(a * 100.0), tuple(b * 100.0))
            if r is None or not 50.0 <= r <= 1000.0:
                return self._reply(ERROR, addr)
            a_cm = (round(a[0] * 100), round(a[1] * 100), round(a[2] * 100))
            b_cm = (round(b[0] * 100), round(b[1] * 100), round(b[2] * 100))
            points = [start + w for w in paths.curve_waypoints(a_cm, b_cm)]
            speed = c[6] / 100.0
            task = Task(TaskKind.MOVE, addr, waypoints=points[1:], speed=speed)
        else:
            points = [self._odo_point(fix, c[0], c[1], c[2])]
            speed = c[3] / 100.0
            task = Task(TaskKind.MOVE, addr, speed=speed)
            if name == "jump":
                task.find_pad, task.over_z, task.over_yaw = str(args[6]), c[2] / 100.0, float(c[4])
        ph.hover(i)
        self._start(task, f"{name} over {fix.pad.id}")
        ph.go_to(i, points[0], speed)
        return []

    def _jump_over(self, task: Task) -> list[SimReply]:
        """The first leg of `jump` is done: over the second pad, then turn to the asked yaw over it."""
        assert task.find_pad is not None
        wanted, task.find_pad = task.find_pad, None
        fix = self._seen(wanted)
        if fix is None:
            self.physics.hover(self.i)
            self.task = None
            log.info("drone %s: jump does not see pad %s", self.id, wanted)
            return self._reply(ERROR_NO_PAD, task.requester) if task.requester is not None else []
        ph, i = self.physics, self.i
        ph.go_to(i, self._odo_point(fix, 0.0, 0.0, task.over_z * 100.0), task.speed)
        # `jump`'s yaw reads like the SDK's other angles: clockwise positive, here from the pad's rocket.
        # The fix gives the heading error of odometry as it gives the position's.
        yaw_error = float(ph.yaw[i]) - fix.world().yaw
        task.turn_to = fix.pad.yaw - task.over_yaw + yaw_error
        return []

    def _other(self, name: str, args: tuple[int | str, ...], addr: Addr) -> list[SimReply]:
        if name == "command":
            self.state_addr = (addr[0], self.p.state_port)
            return self._reply("ok", addr)
        if name == "emergency":
            self._interrupt("emergency")
            self.physics.motors_off(self.i)
            log.info("drone %s: emergency, motors off", self.id)
            return self._reply("ok", addr)
        if name == "speed":
            self.speed_cms = int(args[0])
            return self._reply("ok", addr)
        if name in ("streamon", "streamoff"):
            self.video_on = name == "streamon"
            return self._reply("ok", addr)
        if name == "wifi":
            return self._reply("ok", addr)
        if name in ("mon", "moff", "mdirection") and not self.edu:
            return self._reply(ERROR, addr)  # a Tello without mission pads does not know these
        if name in ("mon", "moff"):
            self.pad_detection = name == "mon"
            if not self.pad_detection:
                self.pads.reset()
            return self._reply("ok", addr)
        if name == "mdirection":
            self.pad_direction = int(args[0])
            return self._reply("ok", addr)
        if name in ("motoron", "motoroff"):
            if self.flying:
                return self._reply(ERROR_FLYING, addr)
            self.motors_idle = name == "motoron"
            return self._reply("ok", addr)
        if name == "ap" and not self.edu:
            return self._reply(ERROR, addr)  # station mode is a Tello EDU's
        if name in ("reboot", "ap"):
            if self.flying:
                return self._reply(ERROR_FLYING, addr)
            out = self._reply(AP_REPLY if name == "ap" else "ok", addr)
            self._reboot()
            # It joins the named network instead of opening its own: gone from this address for good.
            self.joined_other_network = name == "ap"
            return out
        if name in ("setfps", "setbitrate", "setresolution", "downvision"):
            self.video_settings[name] = args[0]
            return self._reply("ok", addr)
        return self._reply(self._read(name), addr)

    def _reboot(self) -> None:
        """A restarted drone has left SDK mode: nothing is sent until the next `command`."""
        log.info("drone %s: rebooting", self.id)
        self.state_addr = None
        self.video_on = False
        self.motors_idle = False
        self.pad_detection = False
        self.pads.reset()
        self.speed_cms = self.p.default_speed_cms

    def _read(self, name: str) -> str:
        if name == "speed?":
            return f"{float(self.speed_cms):.1f}"
        if name == "battery?":
            return str(int(round(self.battery)))
        if name == "time?":
            return f"{int(self.power.motor_time[self.i])}s"
        if name == "wifi?":
            return str(self.p.wifi_snr)
        if name == "sdk?":
            return self.p.sdk_version
        assert name == "sn?", name  # the last read of sdk.COMMANDS
        return f"0TQSIM{self.id[:8].upper():0>8}"

    def collided(self, what: str, speed: float, crashed: bool, now: float) -> None:
        """The world stopped this drone at `what`: a move in progress ends unanswered, as after `stop`;
        a crash cuts the motors."""
        first = self.collision is None or self.collision.what != what or crashed
        self.collision = CollisionRecord(what, speed, crashed, now)
        if crashed:
            self._interrupt("a crash")
            self.physics.motors_off(self.i)
            log.warning("drone %s: crashed into %s at %.2f m/s: motors off", self.id, what, speed)
            return
        if self.task is not None and self.task.kind is not TaskKind.LAND:
            self._interrupt(f"a collision with {what}")
            self.physics.hover(self.i)
        if first:
            log.warning("drone %s: touched %s at %.2f m/s, stopped", self.id, what, speed)

    # ---- time ----------------------------------------------------------------

    def update(self, now: float) -> list[SimReply]:
        """Call after each physics step: the pad detector runs, finished tasks answer, safety rules act."""
        self._detect(now)
        out: list[SimReply] = []
        task = self.task
        if task is not None:
            out = self._progress(task, now)
        if self.flying and (self.task is None or self.task.kind is not TaskKind.LAND):
            if self.battery < self.p.land_battery_pct:
                log.warning("drone %s: battery empty (%.1f %%), landing", self.id, self.battery)
                self._interrupt("battery")
                self._land(None)
            elif self.task is None and now - self.last_cmd > self.p.watchdog_s:
                log.warning("drone %s: no command for %.0f s, landing", self.id, self.p.watchdog_s)
                self._land(None)
        return out

    def _progress(self, task: Task, now: float) -> list[SimReply]:
        ph, i = self.physics, self.i
        if task.kind is TaskKind.TURN:
            done = not ph.turning[i]
        elif task.kind is TaskKind.FLIP:
            done = now >= task.until
        else:
            done = bool(ph.arrived[i])
            if done and task.waypoints:
                ph.go_to(i, task.waypoints.pop(0), task.speed)
                done = False
            elif done and task.find_pad is not None:
                return self._jump_over(task)
            elif done and task.turn_to is not None:
                ph.hover(i)
                ph.turn(i, float(wrap_deg(task.turn_to - float(ph.yaw[i]))))
                task.kind, task.turn_to = TaskKind.TURN, None
                return []
        if not done:
            return []
        if task.kind is TaskKind.LAND:
            ph.motors_off(i)
        else:
            ph.hover(i)
        self.task = None
        self.last_cmd = now
        log.info("drone %s: %s done", self.id, task.kind.value)
        return self._reply("ok", task.requester) if task.requester is not None else []

    def _land(self, requester: Addr | None) -> None:
        ph, i = self.physics, self.i
        target = ph.odo[i].copy()
        target[2] = 0.0
        ph.hover(i)
        ph.go_to(i, target, self.p.land_speed, floor=0.0)
        self._start(Task(TaskKind.LAND, requester), "land")

    def _start(self, task: Task, what: str) -> None:
        self.task = task
        log.info("drone %s: %s started", self.id, what)

    def _interrupt(self, by: str) -> None:
        if self.task is not None:
            log.info("drone %s: %s interrupted by %s (no reply)", self.id, self.task.kind.value, by)
            self.task = None

    def _reply(self, text: str, addr: Addr) -> list[SimReply]:
        f = self.faults
        if f.link_cut or (f.drop_replies > 0.0 and self.rng.random() < f.drop_replies):
            log.debug("drone %s: reply %r dropped (fault)", self.id, text)
            return []
        return [SimReply(text, addr, f.reply_delay_s + f.latency_s)]
