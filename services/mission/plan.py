"""A mission file as the steps the fleet flies: the takeoff, the file's steps, the landing. Pure.

A step gives each drone one action: SDK commands sent one after another, a
hover of some seconds, or a formation position to `go` to (turned into `go`
legs from the twin's pose when the step starts). A drone without an action
in a step hovers through it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from common import goto
from common.missionfile import Mission, Position, hover_seconds
from common.models import Command

SOURCE = "mission"


@dataclass(frozen=True)
class Send:
    commands: tuple[Command, ...]


@dataclass(frozen=True)
class Hover:
    seconds: float


@dataclass(frozen=True)
class GoTo:
    target: Position
    speed: int


Action = Send | Hover | GoTo
LAND_STEP = "land"  # the last step's name: every drone's landing


@dataclass(frozen=True)
class PlanStep:
    name: str
    actions: dict[str, Action] = field(default_factory=dict)
    at: float | None = None  # scheduled start, s after the takeoff was sent; None: once all are done


def plan_of(mission: Mission) -> list[PlanStep]:
    """Step 0 the takeoff, then the file's steps, then the landing, every drone in each."""
    ids = mission.ids
    steps = [PlanStep("takeoff", {i: _send("takeoff") for i in ids})]
    if mission.drones is not None:
        longest = max(len(s) for s in mission.drones.values())
        for k in range(longest):
            actions = {i: _action(seq[k]) for i, seq in mission.drones.items() if k < len(seq)}
            steps.append(PlanStep(f"step {k + 1}", actions, mission.at.get(k + 1)))
    if mission.formation is not None:
        for n, shape in enumerate(mission.formation, 1):
            goals: dict[str, Action] = {i: GoTo(p, mission.speed) for i, p in shape.positions.items()}
            steps.append(PlanStep(f"formation {shape.name or n}", goals, shape.at))
    steps.append(PlanStep(LAND_STEP, {i: _send("land") for i in ids}))
    return steps


def _send(text: str) -> Send:
    return Send((Command.from_text(text, source=SOURCE),))


def _action(text: str) -> Action:
    seconds = hover_seconds(text)
    return Hover(seconds) if seconds is not None else _send(text)


def go_legs(x: float, y: float, z: float, yaw_deg: float, target: Position, speed: int) -> list[Command]:
    """`go` legs in the body frame (x forward, y left, z up, cm) from (x, y, z, yaw) to `target` (world, m).

    None when every axis is within the SDK's 20 cm; offsets over 500 cm are split into equal legs.
    """
    return goto.go_legs(goto.body_cm(target[0] - x, target[1] - y, target[2] - z, yaw_deg), speed, SOURCE)
