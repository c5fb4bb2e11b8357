"""Route files: one CSV per recorded route, written line by line and loaded with full validation.

Layout (UTF-8 text):

    # rrn-route v1 {"id": "1", "created": "2026-12-13T10:00:00Z", "start_state": "ground",
    #                "start": {"x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0}}      <- one line
    step,t,cmd,x,y,z,yaw
    0,0.000,takeoff,0.000,0.000,0.000,0.0
    1,4.210,forward 50,0.010,0.000,0.810,0.0
    ...
    end,12.020,,0.990,-0.510,0.800,-90.0

- The first line is metadata: drone id, creation time (UTC, ISO 8601), the
  state the route started in (`ground`: it begins with `takeoff`; or `air`)
  and the twin's pose when recording started.
- Each step row: `step` (0, 1, ...), `t` (s since recording started, when the
  driver accepted the command), `cmd` (the command's SDK text), and the twin's
  pose at that moment (world frame: m, m, m, deg counter-clockwise).
- The optional last row, `end`, is the pose when recording stopped: the end
  pose of the last step. A route cut short by a crash has no `end` row and
  is still valid.

Every line is flushed as it is written, so a crash loses at most one line.
Loading checks every line and names the file and line of the first bad one.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal, TextIO

from pydantic import ValidationError

from common.linefile import LineFileError, complete_lines
from common.models import Command

MAGIC = "# rrn-route v1 "
HEADER = "step,t,cmd,x,y,z,yaw"
END = "end"
SUFFIX = ".csv"
StartState = Literal["ground", "air"]
_NAME_RE = re.compile(r"^[A-Za-z0-9_\-.]{1,80}$")


class RouteError(ValueError):
    """A route file that cannot be flown; the message names the file and the line."""


@dataclass(frozen=True)
class Pose4:
    """Position (m) and yaw (deg, counter-clockwise positive) in the world frame."""

    x: float
    y: float
    z: float
    yaw: float

    def distance(self, other: Pose4) -> float:
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))


@dataclass(frozen=True)
class Step:
    index: int
    t: float
    command: Command
    pose: Pose4


@dataclass(frozen=True)
class Route:
    name: str
    path: Path
    drone_id: str
    created: str
    start_state: StartState
    start: Pose4
    steps: tuple[Step, ...]
    end: Pose4 | None

    def end_pose_of(self, index: int) -> Pose4 | None:
        """Where step `index` ended: the pose recorded with the next step, or the `end` row."""
        if index + 1 < len(self.steps):
            return self.steps[index + 1].pose
        return self.end


def valid_name(name: str) -> bool:
    return bool(_NAME_RE.match(name)) and name not in {".", ".."}


def utc_iso(t: float) -> str:
    return datetime.fromtimestamp(t, UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


class RouteWriter:
    """Writes one route file as it is recorded; every line is flushed at once."""

    def __init__(self, path: Path, drone_id: str, created: float, start_state: StartState, start: Pose4):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: TextIO | None = open(path, "x", encoding="utf-8", newline="")
        meta = {
            "id": drone_id,
            "created": utc_iso(created),
            "start_state": start_state,
            "start": _pose_dict(start),
        }
        self._line(MAGIC + json.dumps(meta))
        self._line(HEADER)
        self.count = 0

    def append(self, t: float, command: Command, pose: Pose4) -> None:
        self._line(f"{self.count},{t:.3f},{command.sdk_text()},{_pose_csv(pose)}")
        self.count += 1

    def finish(self, t: float, end: Pose4) -> None:
        self._line(f"{END},{t:.3f},,{_pose_csv(end)}")
        self.close()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def _line(self, text: str) -> None:
        assert self._file is not None, "route file already closed"
        self._file.write(text + "\n")
        self._file.flush()


def _pose_csv(p: Pose4) -> str:
    return f"{p.x:.3f},{p.y:.3f},{p.z:.3f},{p.yaw:.1f}"


def _pose_dict(p: Pose4) -> dict[str, float]:
    return {"x": round(p.x, 3), "y": round(p.y, 3), "z": round(p.z, 3), "yaw": round(p.yaw, 1)}


def load_route(path: Path) -> Route:
    """Read and validate a whole route file; RouteError names the file and line of the first problem."""
    try:
        read = complete_lines(path)
    except LineFileError as exc:
        raise RouteError(str(exc)) from None
    lines = read.lines
    if not lines or not lines[0].startswith(MAGIC):
        raise RouteError(f"{path}:1: not a route file (first line must start with {MAGIC.strip()!r})")
    drone_id, created, start_state, start = _parse_meta(path, lines[0][len(MAGIC) :])
    if len(lines) < 2 or lines[1].strip() != HEADER:
        raise RouteError(f"{path}:2: header must be {HEADER!r}")
    steps: list[Step] = []
    end: Pose4 | None = None
    last_t = 0.0
    for number, line in enumerate(lines[2:], start=3):
        where = f"{path}:{number}"
        if not line.strip():
            raise RouteError(f"{where}: empty line")
        if end is not None:
            raise RouteError(f"{where}: nothing may follow the {END!r} row")
        cells = line.split(",")
        if len(cells) != 7:
            raise RouteError(f"{where}: expected 7 fields ({HEADER}), got {len(cells)}")
        t = _number(where, "t", cells[1])
        if t < last_t:
            raise RouteError(f"{where}: t={t} goes back in time (previous {last_t})")
        last_t = t
        pose = Pose4(*(_number(where, n, c) for n, c in zip(("x", "y", "z", "yaw"), cells[3:7])))
        if not -180.0 <= pose.yaw <= 180.0:
            raise RouteError(f"{where}: yaw={pose.yaw} out of range -180..180")
        if cells[0] == END:
            if cells[2]:
                raise RouteError(f"{where}: the {END!r} row has no command")
            end = pose
            continue
        if cells[0] != str(len(steps)):
            raise RouteError(f"{where}: step must be {len(steps)}, got {cells[0]!r}")
        try:
            command = Command.from_text(cells[2])
        except ValidationError as exc:
            raise RouteError(f"{where}: bad command {cells[2]!r}: {exc.errors()[0]['msg']}") from None
        except ValueError as exc:
            raise RouteError(f"{where}: bad command {cells[2]!r}: {exc}") from None
        steps.append(Step(len(steps), t, command, pose))
    if not steps:
        raise RouteError(f"{path}:{len(lines)}: route has no commands")
    if start_state == "ground" and steps[0].command.cmd != "takeoff":
        raise RouteError(f"{path}:3: a route that starts on the ground must begin with takeoff")
    return Route(path.stem, path, drone_id, created, start_state, start, tuple(steps), end)


def _parse_meta(path: Path, text: str) -> tuple[str, str, StartState, Pose4]:
    where = f"{path}:1"
    try:
        meta = json.loads(text)
    except ValueError:
        raise RouteError(f"{where}: metadata is not JSON") from None
    if not isinstance(meta, dict):
        raise RouteError(f"{where}: metadata must be a JSON object")
    state = meta.get("start_state")
    if state not in ("ground", "air"):
        raise RouteError(f"{where}: start_state must be 'ground' or 'air', got {state!r}")
    start = meta.get("start")
    if not isinstance(start, dict) or not all(
        isinstance(start.get(k), (int, float)) for k in ("x", "y", "z", "yaw")
    ):
        raise RouteError(f"{where}: start must be an object with numbers x, y, z, yaw")
    created = meta.get("created")
    drone_id = meta.get("id")
    if not isinstance(created, str) or not isinstance(drone_id, str):
        raise RouteError(f"{where}: id and created must be strings")
    return (
        drone_id,
        created,
        state,
        Pose4(float(start["x"]), float(start["y"]), float(start["z"]), float(start["yaw"])),
    )


def _number(where: str, name: str, cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise RouteError(f"{where}: {name} is not a number: {cell[:20]!r}") from None
    if not math.isfinite(value):
        raise RouteError(f"{where}: {name} is not a finite number")
    return value


def _created_of(path: Path) -> str:
    """The `created` stamp of a route file's metadata line, or "" if it has none."""
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
        meta = json.loads(first[len(MAGIC) :]) if first.startswith(MAGIC) else {}
    except (OSError, ValueError):
        return ""
    created = meta.get("created") if isinstance(meta, dict) else None
    return created if isinstance(created, str) else ""


class RouteStore:
    """The route files of one drone: `<routes_dir>/<id>/<name>.csv`."""

    def __init__(self, routes_dir: Path, drone_id: str):
        self.dir = routes_dir / drone_id
        self.drone_id = drone_id

    def path_of(self, name: str) -> Path:
        if not valid_name(name):
            raise RouteError(f"route name {name!r}: use letters, digits, '_', '-' or '.'")
        return self.dir / f"{name}{SUFFIX}"

    def new_name(self, created: float) -> str:
        stamp = datetime.fromtimestamp(created, UTC).strftime("%Y%m%d-%H%M%S")
        name = f"route-{stamp}"
        n = 1
        while self.path_of(name).exists():
            n += 1
            name = f"route-{stamp}-{n}"
        return name

    def names(self) -> list[str]:
        """Route names, oldest first by their recorded creation time (unreadable files first, by name)."""
        if not self.dir.is_dir():
            return []
        files = [p for p in self.dir.iterdir() if p.suffix == SUFFIX and p.is_file()]
        files.sort(key=lambda p: (_created_of(p), p.name))
        return [p.stem for p in files]

    def resolve(self, name: str) -> Path:
        """The file of route `name`, or of the newest route for `last`."""
        if name == "last":
            names = self.names()
            if not names:
                raise RouteError(f"no routes recorded for drone {self.drone_id} in {self.dir}")
            name = names[-1]
        path = self.path_of(name)
        if not path.is_file():
            raise RouteError(f"no route {name!r} for drone {self.drone_id} in {self.dir}")
        return path

    def load(self, name: str) -> Route:
        return load_route(self.resolve(name))
