"""Fleet mission files (docs/missions.md): per drone a sequence of steps, or a formation and its changes.

A mission is validated once, where it is read (tello-cli) and again where it is
flown (services/mission): every error names the step and the field, e.g.

    mission m.toml: drones.2 step 3: forward: distance 5000 out of range 20..500

Steps of a sequence are SDK moves (`forward 50`, `cw 90`, `go 50 0 20 60`,
`curve ...`, `flip l`, `speed 60`) or `hover S` / `wait S` (hover S seconds).
`takeoff` and `land` are the mission's own: every drone takes off together
before step 1 and lands together after the last step.
"""

from __future__ import annotations

import json
import math
import tomllib
from itertools import combinations
from pathlib import Path
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from common import keys
from common.models import Command

HOVER_WORDS = ("hover", "wait")
MAX_HOVER_S = 60.0
STEP_COMMANDS = frozenset(
    {"forward", "back", "left", "right", "up", "down", "cw", "ccw", "go", "curve", "flip", "speed"}
)
MAX_STEPS = 200
MAX_DRONES = 64


class MissionError(ValueError):
    """A mission file that cannot be flown; the message names the file, the step and the field."""


def hover_seconds(text: str) -> float | None:
    """The seconds of a `hover S` / `wait S` step, None for any other text."""
    words = text.split()
    if len(words) != 2 or words[0].lower() not in HOVER_WORDS:
        return None
    try:
        seconds = float(words[1])
    except ValueError:
        raise ValueError(f"{words[0]}: seconds must be a number, got {words[1][:20]!r}") from None
    if not 0.0 <= seconds <= MAX_HOVER_S:
        raise ValueError(f"{words[0]}: seconds {seconds:g} out of range 0..{MAX_HOVER_S:g}")
    return seconds


def _step(text: str) -> str:
    if hover_seconds(text) is not None:
        return text.strip()
    command = Command.from_text(text)  # the SDK's words and ranges (common.sdk)
    if command.cmd not in STEP_COMMANDS:
        raise ValueError(
            f"{command.cmd!r} is not a mission step (moves, turns, go, curve, flip, speed, hover S); "
            "takeoff and land are the mission's own"
        )
    return command.sdk_text()


def _drone_id(drone_id: str) -> str:
    return keys.validate_id(drone_id)


MAX_AT_S = 3600.0  # the latest a step may be scheduled, s after takeoff (a formation's `at` as well)

Step = Annotated[str, AfterValidator(_step)]
DroneId = Annotated[str, AfterValidator(_drone_id)]
Position = tuple[float, float, float]  # world frame (REP-103), m: x forward, y left, z up


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Formation(_File):
    """One shape of the fleet: where each drone goes, and optionally when the change starts."""

    name: str = Field("", max_length=64)
    at: float | None = Field(None, ge=0.0, le=MAX_AT_S)  # s after the takeoff began; None: once all are done
    positions: dict[DroneId, Position]

    @model_validator(mode="after")
    def _finite_and_above_ground(self) -> Formation:
        for drone, p in self.positions.items():
            if not all(math.isfinite(v) for v in p):
                raise ValueError(f"positions.{drone}: not finite numbers")
            if p[2] <= 0.2:
                raise ValueError(f"positions.{drone}: z = {p[2]:g} m is not in the air (> 0.2 m)")
        return self


class Mission(_File):
    """A fleet mission: exactly one of `drones` (sequences) or `formation` (shapes)."""

    name: str = Field(max_length=64)
    drones: dict[DroneId, list[Step]] | None = None
    # sequences: step number (1-based) -> scheduled start, s after takeoff began (finite: an endless
    # wait would hover the fleet, the mission holding its tokens, until the batteries ran down)
    at: dict[int, Annotated[float, Field(ge=0.0, le=MAX_AT_S, allow_inf_nan=False)]] = {}
    formation: list[Formation] | None = None
    speed: int = Field(50, ge=10, le=100)  # cm/s of a formation's `go` moves
    separation: float | None = Field(None, gt=0.0, le=20.0)  # m: least distance within every formation

    @model_validator(mode="after")
    def _one_kind(self) -> Mission:
        if (self.drones is None) == (self.formation is None):
            raise ValueError("give exactly one of `drones` (a sequence per drone) or `formation`")
        if self.drones is not None:
            self._check_sequences(self.drones)
        if self.formation is not None:
            self._check_formation(self.formation)
        return self

    def _check_sequences(self, drones: dict[str, list[str]]) -> None:
        if not drones or len(drones) > MAX_DRONES:
            raise ValueError(f"drones: give 1..{MAX_DRONES} drones")
        longest = max(len(s) for s in drones.values())
        if longest > MAX_STEPS:
            raise ValueError(f"drones: at most {MAX_STEPS} steps per drone")
        for step in self.at:
            if not 1 <= step <= longest:
                raise ValueError(f"at.{step}: no step {step} (the longest sequence has {longest})")
        _increasing("at", [self.at[k] for k in sorted(self.at)], [f"at.{k}" for k in sorted(self.at)])

    def _check_formation(self, shapes: list[Formation]) -> None:
        if not shapes or len(shapes) > MAX_STEPS:
            raise ValueError(f"formation: give 1..{MAX_STEPS} formations")
        if self.at:
            raise ValueError("at: a formation schedules its changes with each formation's own `at`")
        drones = set(shapes[0].positions)
        if not drones or len(drones) > MAX_DRONES:
            raise ValueError(f"formation 1: give 1..{MAX_DRONES} drones")
        for n, shape in enumerate(shapes, 1):
            if set(shape.positions) != drones:
                raise ValueError(
                    f"formation {n} ({shape.name or 'unnamed'}): positions must name the drones of formation 1 "
                    f"({', '.join(sorted(drones))}), got {', '.join(sorted(shape.positions))}"
                )
            if self.separation is not None:
                for a, b in combinations(sorted(shape.positions), 2):
                    d = math.dist(shape.positions[a], shape.positions[b])
                    if d < self.separation:
                        raise ValueError(
                            f"formation {n} ({shape.name or 'unnamed'}): drones {a} and {b} are {d:.2f} m apart, "
                            f"under the separation {self.separation:g} m"
                        )
        timed = [(n, s.at) for n, s in enumerate(shapes, 1) if s.at is not None]
        _increasing("formation", [t for _, t in timed], [f"formation {n}.at" for n, _ in timed])

    @property
    def ids(self) -> list[str]:
        if self.drones is not None:
            return list(self.drones)
        assert self.formation is not None
        return list(self.formation[0].positions)


def _increasing(what: str, times: list[float], names: list[str]) -> None:
    for k in range(1, len(times)):
        if times[k] <= times[k - 1]:
            raise ValueError(f"{names[k]}: {times[k]:g} s is not after {names[k - 1]} ({times[k - 1]:g} s)")


def _where(loc: tuple[int | str, ...]) -> str:
    """pydantic's location as the file's words: `drones.2 step 3`, `formation 2.positions.4`."""
    out: list[str] = []
    for k, part in enumerate(loc):
        parent = loc[k - 2] if k >= 2 else None
        if isinstance(part, int) and parent == "drones":
            out.append(f" step {part + 1}")
        elif isinstance(part, int) and loc[k - 1] == "formation":
            out.append(f" {part + 1}")
        elif isinstance(part, int):
            out.append(f"[{part}]")
        else:
            out.append(f".{part}" if out else str(part))
    return "".join(out)


def reason(exc: ValidationError) -> str:
    """One line naming each bad step or field and what is wrong with it."""
    parts = []
    for err in exc.errors():
        where = _where(tuple(err["loc"]))
        msg = err["msg"].removeprefix("Value error, ")
        parts.append(f"{where}: {msg}" if where else msg)
    return "; ".join(parts)


def parse_mission(data: object, source: str = "mission") -> Mission:
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        raise MissionError(f"{source}: {reason(exc)}") from None


def load_mission(path: str | Path) -> Mission:
    """Read and validate a TOML mission file; MissionError names the file, the step and the field."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise MissionError(f"mission {p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise MissionError(f"mission {p}: not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"mission {p}: not TOML: {exc}") from None
    return parse_mission(data, f"mission {p}")


def run_payload(mission: Mission) -> bytes:
    """The message on tello/fleet/mission/control that runs `mission` (services/mission)."""
    return json.dumps({"action": "run", "mission": mission.model_dump(mode="json")}).encode()
