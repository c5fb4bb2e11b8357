"""A FleetMission on a hand-driven clock, and the poses and driver events it is fed."""

from __future__ import annotations

from dataclasses import dataclass, field

from common.missionfile import Mission
from common.models import Command, Event, FlightState
from services.mission.config import MissionConfig
from services.mission.control import Control
from services.mission.fleet import Effects, FleetMission
from tests.support import messages


@dataclass
class Clock:
    now: float = 1000.0

    def __call__(self) -> float:
        return self.now


@dataclass
class Rig:
    """The core with its clock; every pose is fresh at `now` unless a test says otherwise."""

    ids: list[str]
    cfg: MissionConfig = field(default_factory=lambda: MissionConfig(outcome_timeout_s=10.0))
    clock: Clock = field(default_factory=Clock)
    where: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.core = FleetMission(self.ids, self.cfg, self.clock)
        for i in self.ids:
            self.where.setdefault(i, (0.0, float(i) if i.isdigit() else 0.0, 0.0, 0.0))
        self.poses()

    def poses(self, state: FlightState = FlightState.STANDBY) -> None:
        for i in self.ids:
            x, y, z, yaw = self.where[i]
            self.core.on_pose(messages.pose(i, self.clock.now, x=x, y=y, z=z, yaw=yaw, state=state))

    def run(self, mission: Mission) -> Effects:
        return self.core.on_control(Control("run", mission))

    def advance(self, seconds: float, state: FlightState = FlightState.HOVERING) -> Effects:
        self.clock.now += seconds
        self.poses(state)
        return self.core.tick()

    def event(self, drone: str, type_: str, command: Command | None = None, **fields: object) -> Effects:
        ev = Event.model_validate(
            {
                "type": type_,
                "id": drone,
                "t": self.clock.now,
                "token": command.token if command else None,
                "cmd": command.sdk_text() if command else None,
                **fields,
            }
        )
        return self.core.on_event(drone, ev)

    def ok(self, drone: str, command: Command) -> Effects:
        return self.event(drone, "answered", command, reply="ok")


def texts(out: Effects) -> dict[str, list[str]]:
    got: dict[str, list[str]] = {}
    for drone, c in out.commands:
        got.setdefault(drone, []).append(c.sdk_text())
    return got


def by_drone(out: Effects) -> dict[str, Command]:
    return {drone: c for drone, c in out.commands}
