"""Fly test routes in the sim's pure model, in-process, and feed the twin its state stream.

THESIS_ROUTES are the three routes of the thesis's first experiment (section
7.1, Figure 7.1), flown the way its pilot flew them at 0.5 m/s: a Move key
starts a motion (one `rc` with 50 on one stick, what teleop's stick mode
sends) that lasts until the next Stop (`stop`); no route turns, the sides are
flown sideways and backwards. PROJECT_ROUTES are the project's own extra
routes (SDK moves, a turn), not the thesis's.

No sockets and no sleeps: the sim's World is stepped at its physics rate on
a simulated clock; every 100 ms (with a little receive jitter, as over Wi-Fi)
a state datagram is formatted by the sim, parsed by common.sdk as the driver
does, and handed to a DroneTwin, next to the sim's ground truth at the same
instant. Commands go to the twin the way the driver reports them (seen on
tello/<id>/cmd, then an `answered` event). bench/ may import this module.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from common.models import Command, Event, FlightState, Pose, SimTruth, StateFrame
from common.pads import PadLayout
from services.sim.config import SimConfig
from services.sim.world import World
from services.twin.config import TwinConfig
from services.twin.twin import DroneTwin

ADDR = ("127.0.0.1", 9000)
T0 = 1_800_000_000.0


@dataclass(frozen=True)
class Cmd:
    """An answered SDK command, sent when the previous step is done; then the pilot waits `pause` s."""

    text: str
    pause: float = 0.0


@dataclass(frozen=True)
class Hold:
    """Send `text` (an rc command, not answered) and let it act for `seconds`."""

    text: str
    seconds: float


Step = Cmd | Hold

SPEED_MPS = 0.5  # the thesis's maximum speed (section 7.1); an rc stick of 50 flies it in the sim
PILOT_PAUSE_S = 1.5  # a pilot's pause after Takeoff and after each Stop
_STICK = {"forward": "rc 0 50 0 0", "back": "rc 0 -50 0 0", "right": "rc 50 0 0 0", "left": "rc -50 0 0 0"}


def move(key: str, metres: float) -> Hold:
    """A Move key held for `metres` at SPEED_MPS (the next Stop ends it; its braking adds what the start lost)."""
    return Hold(_STICK[key], metres / SPEED_MPS)


TAKEOFF = Cmd("takeoff", PILOT_PAUSE_S)
STOP = Cmd("stop", PILOT_PAUSE_S)
LAND = Cmd("land")

# Table 7.1's 14 commands. The thesis gives the sequence, a forward leg of about 1.8 m (section 7.2.1)
# and a landing at the takeoff's north coordinate (7.1); the other legs are ours: the outline of the
# letter L, 1.0 m wide, inside the thesis's 2 m x 3 m test area.
THESIS_L: list[Step] = [
    TAKEOFF,
    move("forward", 1.8),
    STOP,
    move("right", 0.5),
    STOP,
    move("back", 1.2),
    STOP,
    move("right", 0.5),
    STOP,
    move("back", 0.6),
    STOP,
    move("left", 1.0),
    STOP,
    LAND,
]

THESIS_ROUTES: dict[str, list[Step]] = {
    # Figure 7.1 (a): 2 m north (forward), 1 m east (right), 2 m south, 1 m west, a Stop after each side.
    "thesis_rectangle_stops": [
        TAKEOFF,
        move("forward", 2.0),
        STOP,
        move("right", 1.0),
        STOP,
        move("back", 2.0),
        STOP,
        move("left", 1.0),
        STOP,
        LAND,
    ],
    # Figure 7.1 (b): the same sides, each Move key straight after the last, one Stop at the end.
    "thesis_rectangle_no_stops": [
        TAKEOFF,
        move("forward", 2.0),
        move("right", 1.0),
        move("back", 2.0),
        move("left", 1.0),
        STOP,
        LAND,
    ],
    "thesis_l": THESIS_L,
}

# The project's own routes: SDK moves at `speed 50` over a 3 m x 2 m box, and an L that turns 90 deg halfway
# (where body-frame and world-frame velocities differ).
PROJECT_ROUTES: dict[str, list[Step]] = {
    "project_box_moves": [
        Cmd("takeoff"),
        Cmd("speed 50"),
        Cmd("forward 300"),
        Hold("rc 0 0 0 0", 1.0),
        Cmd("left 200"),
        Hold("rc 0 0 0 0", 1.0),
        Cmd("back 300"),
        Hold("rc 0 0 0 0", 1.0),
        Cmd("right 200"),
        Hold("rc 0 0 0 0", 1.0),
        Cmd("land"),
    ],
    "project_turn_l": [
        Cmd("takeoff"),
        Cmd("speed 50"),
        Cmd("forward 300"),
        Cmd("ccw 90"),
        Cmd("forward 200"),
        Hold("rc 0 0 0 0", 1.0),
        Cmd("land"),
    ],
}

ROUTES: dict[str, list[Step]] = {**THESIS_ROUTES, **PROJECT_ROUTES}


@dataclass
class Sample:
    truth: SimTruth
    pose: Pose
    frame: StateFrame  # what the twin was fed


@dataclass
class Flight:
    samples: list[Sample] = field(default_factory=list)
    transitions: list[float] = field(default_factory=list)  # times the truth's flight state changed

    def errors(self) -> list[float]:
        return [
            math.dist((s.pose.x, s.pose.y, s.pose.z), (s.truth.x, s.truth.y, s.truth.z)) for s in self.samples
        ]

    def path_length(self) -> float:
        pts = [(s.truth.x, s.truth.y, s.truth.z) for s in self.samples]
        return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))

    def flown(self) -> list[float]:
        """Truth distance flown up to each sample."""
        out, total = [0.0], 0.0
        for a, b in zip(self.samples, self.samples[1:]):
            total += math.dist((a.truth.x, a.truth.y, a.truth.z), (b.truth.x, b.truth.y, b.truth.z))
            out.append(total)
        return out

    def agreement(self, margin_s: float = 0.3) -> float:
        """Share of frames whose twin flight state equals the truth's, away from truth transitions."""
        kept = [s for s in self.samples if all(abs(s.truth.t - t) > margin_s for t in self.transitions)]
        return sum(s.pose.flight_state is s.truth.flight_state for s in kept) / len(kept)

    def disagreements(self, margin_s: float = 0.3) -> list[tuple[float, str, str]]:
        return [
            (round(s.truth.t - T0, 2), s.truth.flight_state.value, s.pose.flight_state.value)
            for s in self.samples
            if all(abs(s.truth.t - t) > margin_s for t in self.transitions)
            and s.pose.flight_state is not s.truth.flight_state
        ]


def fly(
    route: list[Step],
    seed: int = 0,
    twin_cfg: TwinConfig | None = None,
    sim_cfg: SimConfig | None = None,
    state_hz: float = 10.0,
    physics_hz: float = 50.0,
    recv_jitter_s: float = 0.008,
    pads: PadLayout | None = None,
    twin_pads: bool = True,
) -> Flight:
    """`pads` lays mission pads on the sim's floor (an EDU: frames carry the pad prefix; a route's `mon`
    turns detection on); the twin knows the same layout unless `twin_pads` is False (then it sees the
    same frames and ignores their pad fields: the same flight without fixes)."""
    sim_cfg = sim_cfg or SimConfig(seed=seed, mission_pad=pads is not None)
    clock = [T0]
    world = World(["1"], sim_cfg.world_params(pads or PadLayout(layout=())), T0)
    twin = DroneTwin(
        "1",
        twin_cfg or TwinConfig(),
        None,
        wall=lambda: clock[0],
        mono=lambda: clock[0],
        pads=pads if pads is not None and twin_pads else PadLayout(layout=()),
    )
    jitter = random.Random(seed)
    flight = Flight()
    dt = 1.0 / physics_hz
    next_state = T0
    seq = 0
    last_truth_state: FlightState | None = None

    def advance(until: float) -> list[str]:
        nonlocal next_state, seq, last_truth_state
        replies: list[str] = []
        while clock[0] < until - 1e-9:
            clock[0] += dt
            now = clock[0]
            replies += [r.text for _, r in world.step(now)]
            truth_state = world.drones[0].flight_state()
            if last_truth_state is not None and truth_state is not last_truth_state:
                flight.transitions.append(now)
            last_truth_state = truth_state
            if now >= next_state - 1e-9:
                next_state += 1.0 / state_hz
                values = world.states()[0]
                truth = world.truths(now)[0]
                recv_time = now + abs(jitter.gauss(0.002, recv_jitter_s))
                frame = StateFrame.from_datagram("1", seq, recv_time, world.datagram(values))
                seq += 1
                pose, _ = twin.on_frame(frame)
                flight.samples.append(Sample(truth, pose, frame))
        return replies

    def send(text: str) -> list[str]:
        twin.on_command(Command.from_text(text))
        return [r.text for r in world.handle(0, text, ADDR, clock[0])]

    world.handle(0, "command", ADDR, clock[0])
    advance(T0 + 1.0)
    for step in route:
        if isinstance(step, Hold):
            send(step.text)
            advance(clock[0] + step.seconds)
            continue
        replies = send(step.text)
        deadline = clock[0] + 30.0
        while not replies:
            if clock[0] > deadline:
                raise AssertionError(f"no reply to {step.text!r}")
            replies = advance(clock[0] + dt)
        twin.on_event(Event(type="answered", id="1", t=clock[0], cmd=step.text, reply=replies[0]))
        if replies[0] != "ok":
            raise AssertionError(f"{step.text!r} answered {replies[0]!r}")
        advance(clock[0] + step.pause)
    advance(clock[0] + 1.0)
    return flight
