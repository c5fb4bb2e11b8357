"""Fly a route in the sim's pure model and feed every state frame to a twin, in-process, on a simulated clock.

No sockets and no Zenoh: services.sim.world.World steps the physics at 50 Hz
and samples a state datagram at 10 Hz; each datagram is parsed as the driver
does (StateFrame.from_datagram) with a receive time a little after its send
time, and handed to services.twin.twin.DroneTwin. Commands reach the twin as
the driver would report them (cmd, then `sent`, then `answered`).

The routes are the thesis's three, in a 2 x 3 m room at 0.5 m/s, and a diagonal one.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Callable, Protocol

from common.models import Command, Event, Pose, SimTruth, StateFrame
from services.sim.config import SimConfig
from services.sim.world import World
from services.twin.config import TwinConfig
from services.twin.twin import DroneTwin

PHYSICS_DT = 0.02
STATE_EVERY = 5  # physics steps per state datagram: 10 Hz
T0 = 1_800_000_000.0
CLIENT = ("127.0.0.1", 40000)


@dataclass(frozen=True)
class Step:
    """One route step: an SDK command (answered ones are awaited), or a pause of `wait` seconds."""

    cmd: str | None = None
    wait: float = 0.0


def _route(*texts: str | float) -> tuple[Step, ...]:
    return tuple(Step(wait=t) if isinstance(t, float) else Step(cmd=t) for t in texts)


_START = ("command", "takeoff", 1.0, "speed 50")
_END = (2.0, "land", 1.0)

# x forward, y left (REP-103). Rectangle 3 m x 2 m; the L is 3 m then 2 m.
ROUTES: dict[str, tuple[Step, ...]] = {
    "rectangle_stops": _route(*_START, "forward 300", 2.0, "left 200", 2.0, "back 300", 2.0, "right 200", *_END),
    # Without stops: the sticks turn each corner at 0.5 m/s (rc 50), no hover in between.
    "rectangle_no_stops": _route(*_START, "rc 0 50 0 0", 6.0, "rc -50 0 0 0", 4.0, "rc 0 -50 0 0", 6.0,
                                 "rc 50 0 0 0", 4.0, "rc 0 0 0 0", *_END),
    "l_shape": _route(*_START, "forward 300", 2.0, "left 200", *_END),
    # Not the thesis's: a diagonal out and back, where summing |vx| + |vy| overstates the distance by 41 %.
    "diagonal": _route(*_START, "rc -35 35 0 0", 5.0, "rc 0 0 0 0", 2.0, "rc 35 -35 0 0", 5.0, "rc 0 0 0 0", *_END),
}
THESIS_ROUTES = ("rectangle_stops", "rectangle_no_stops", "l_shape")


class Estimator(Protocol):
    def update(self, frame: StateFrame) -> tuple[float, float, float]: ...


@dataclass
class Sample:
    truth: SimTruth
    pose: Pose
    other: tuple[float, float, float] | None  # a second estimator's (x, y, z), if one was given


@dataclass
class Flight:
    samples: list[Sample] = field(default_factory=list)


class _Flyer:
    def __init__(self, sim: SimConfig, twin_cfg: TwinConfig, other: Estimator | None, seed: int,
                 latency: Callable[[random.Random], float]):
        self.now = T0
        self.world = World(["1"], sim.world_params(), self.now)
        self.twin = DroneTwin("1", twin_cfg, wall=lambda: self.now, mono=lambda: self.now)
        self.other = other
        self.rng = random.Random(seed)
        self.latency = latency
        self.ticks = 0
        self.seq = 0
        self.flight = Flight()
        self.pending: str | None = None

    def send(self, text: str) -> None:
        cmd = Command.from_text(text, source="bench")
        self.twin.on_command(cmd)
        self.twin.on_event(self._event("sent", text))
        replies = self.world.handle(0, text, CLIENT, self.now)
        if cmd.answered:
            self.pending = text
            self._answer([r.text for r in replies])

    def _answer(self, texts: list[str]) -> None:
        for text in texts:
            if self.pending is not None:
                self.twin.on_event(self._event("answered", self.pending, reply=text))
                self.pending = None

    def _event(self, kind: str, text: str, reply: str | None = None) -> Event:
        return Event.model_validate({"type": kind, "id": "1", "t": self.now, "cmd": text, "reply": reply,
                                     "source": "bench"})

    def tick(self) -> None:
        self.now += PHYSICS_DT
        self.ticks += 1
        self._answer([reply.text for _, reply in self.world.step(self.now)])
        if self.ticks % STATE_EVERY:
            return
        values = self.world.states()[0]
        data = self.world.datagram(values)
        truth = self.world.truths(self.now)[0]
        self.seq += 1
        frame = StateFrame.from_datagram("1", self.seq, self.now + self.latency(self.rng), data)
        pose, _ = self.twin.on_frame(frame)
        other = self.other.update(frame) if self.other is not None else None
        self.flight.samples.append(Sample(truth, pose, other))

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / PHYSICS_DT))):
            self.tick()


def loopback_latency(rng: random.Random) -> float:
    """Datagram send -> driver receive on loopback: about 1 ms with a tail (measured by bench/state_latency.py)."""
    return 0.0005 + rng.expovariate(1.0 / 0.0007)


def fly(route: tuple[Step, ...], sim: SimConfig | None = None, twin_cfg: TwinConfig | None = None,
        other: Estimator | None = None, seed: int = 0, limit_s: float = 30.0,
        latency: Callable[[random.Random], float] = loopback_latency) -> Flight:
    """Fly `route`; every state frame's truth and twin pose (and `other`'s estimate) in order."""
    flyer = _Flyer(sim or SimConfig(seed=seed), twin_cfg or TwinConfig(), other, seed, latency)
    flyer.run(0.5)  # frames on the ground first, as when the stack starts
    for step in route:
        if step.cmd is None:
            flyer.run(step.wait)
            continue
        flyer.send(step.cmd)
        waited = 0.0
        while flyer.pending is not None:
            if waited > limit_s:
                raise RuntimeError(f"{step.cmd}: no answer from the sim within {limit_s} s")
            flyer.tick()
            waited += PHYSICS_DT
    return flyer.flight
