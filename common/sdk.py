"""The Tello SDK 2.0 (with the EDU's mission pads, and SDK 3.0's additions) as data: the command
grammar with its ranges, and the state datagram.

Both the driver (which validates and parses) and the simulator (which answers
and formats) read the same table, so the two cannot disagree on a range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class ArgKind(Enum):
    INT = "int"
    CHOICE = "choice"  # one word of `choices`
    TEXT = "text"


@dataclass(frozen=True)
class Arg:
    name: str
    kind: ArgKind
    lo: int = 0
    hi: int = 0
    choices: tuple[str, ...] = ()


class Reply(Enum):
    OK = "ok"  # answered with ok/error once finished
    VALUE = "value"  # a read: answered with a value
    NONE = "none"  # rc: never answered


@dataclass(frozen=True)
class CommandSpec:
    name: str
    args: tuple[Arg, ...]
    reply: Reply
    moves: bool  # a flight command: needs the drone in the air (or takes it there)
    doc: str
    # Trailing arguments given all together or not at all: `go`/`curve` with a mission pad.
    optional: tuple[Arg, ...] = ()
    # Harmless to send twice: a second copy does not change where the drone is. Only these may be
    # re-sent when the answer is late: UDP loses the drone's `ok`, not only the command, and a
    # repeated move would fly again. New commands default to not repeatable, the safe side.
    repeatable: bool = False
    # A straight move: its unit vector in the body frame (forward, left, up), REP-103 like the world.
    direction: tuple[float, float, float] | None = None
    # A rotation: +1 counter-clockwise (the world's yaw grows), -1 clockwise; 0 for everything else.
    turn: int = 0


def _dist(n: str) -> Arg:
    return Arg(n, ArgKind.INT, 20, 500)


def _coord(n: str) -> Arg:
    return Arg(n, ArgKind.INT, -500, 500)


def _rc(n: str) -> Arg:
    return Arg(n, ArgKind.INT, -100, 100)


FLIP_DIRECTIONS = ("l", "r", "f", "b")
PAD_IDS = tuple(f"m{k}" for k in range(1, 9))
# m-1: the first pad the drone's algorithm finds; m-2: the nearest one.
MID_CHOICES = (*PAD_IDS, "m-1", "m-2")


def _mid(n: str) -> Arg:
    return Arg(n, ArgKind.CHOICE, choices=MID_CHOICES)


def _speed(hi: int) -> Arg:
    return Arg("speed", ArgKind.INT, 10, hi)


def _choice(n: str, *choices: str) -> Arg:
    return Arg(n, ArgKind.CHOICE, choices=choices)


_SPECS = [
    CommandSpec("command", (), Reply.OK, False, "enter SDK mode", repeatable=True),
    CommandSpec("takeoff", (), Reply.OK, True, "take off to about 80 cm"),
    CommandSpec("land", (), Reply.OK, True, "land", repeatable=True),
    CommandSpec(
        "emergency", (), Reply.OK, False, "stop the motors at once (the drone falls)", repeatable=True
    ),
    CommandSpec("stop", (), Reply.OK, True, "hover in place", repeatable=True),
    CommandSpec("streamon", (), Reply.OK, False, "video on", repeatable=True),
    CommandSpec("streamoff", (), Reply.OK, False, "video off", repeatable=True),
    *(
        CommandSpec(d, (_dist("x"),), Reply.OK, True, f"fly {d} x cm (20-500)", direction=v)
        for d, v in (
            ("up", (0.0, 0.0, 1.0)),
            ("down", (0.0, 0.0, -1.0)),
            ("left", (0.0, 1.0, 0.0)),
            ("right", (0.0, -1.0, 0.0)),
            ("forward", (1.0, 0.0, 0.0)),
            ("back", (-1.0, 0.0, 0.0)),
        )
    ),
    CommandSpec(
        "cw", (Arg("x", ArgKind.INT, 1, 360),), Reply.OK, True, "rotate clockwise x deg (1-360)", turn=-1
    ),
    CommandSpec(
        "ccw",
        (Arg("x", ArgKind.INT, 1, 360),),
        Reply.OK,
        True,
        "rotate counter-clockwise x deg (1-360)",
        turn=1,
    ),
    CommandSpec("flip", (_choice("x", *FLIP_DIRECTIONS),), Reply.OK, True, "flip l, r, f or b"),
    CommandSpec(
        "go",
        (_coord("x"), _coord("y"), _coord("z"), _speed(100)),
        Reply.OK,
        True,
        "fly to x y z cm in the drone frame (or in pad mid's frame) at speed cm/s (10-100)",
        optional=(_mid("mid"),),
    ),
    CommandSpec(
        "curve",
        (
            _coord("x1"),
            _coord("y1"),
            _coord("z1"),
            _coord("x2"),
            _coord("y2"),
            _coord("z2"),
            _speed(60),
        ),
        Reply.OK,
        True,
        "fly a curve through x1 y1 z1 to x2 y2 z2 cm (drone frame, or pad mid's) at speed cm/s (10-60)",
        optional=(_mid("mid"),),
    ),
    CommandSpec(
        "jump",
        (
            _coord("x"),
            _coord("y"),
            _coord("z"),
            _speed(100),
            Arg("yaw", ArgKind.INT, -360, 360),
            _mid("mid1"),
            _mid("mid2"),
        ),
        Reply.OK,
        True,
        "fly to x y z cm in pad mid1's frame, find pad mid2, turn to yaw deg over it at height z",
    ),
    CommandSpec("mon", (), Reply.OK, False, "mission-pad detection on", repeatable=True),
    CommandSpec("moff", (), Reply.OK, False, "mission-pad detection off", repeatable=True),
    CommandSpec(
        "mdirection",
        (Arg("x", ArgKind.INT, 0, 2),),
        Reply.OK,
        False,
        "pad detection: 0 downward camera (20 Hz), 1 forward (20 Hz), 2 both (10 Hz each)",
        repeatable=True,
    ),
    CommandSpec("motoron", (), Reply.OK, False, "SDK 3.0: motors on at idle, on the ground", repeatable=True),
    CommandSpec("motoroff", (), Reply.OK, False, "SDK 3.0: motors off after motoron", repeatable=True),
    CommandSpec("throwfly", (), Reply.OK, True, "SDK 3.0: take off when thrown within 5 s"),
    CommandSpec("reboot", (), Reply.OK, False, "SDK 3.0: restart the drone (the link goes)"),
    CommandSpec(
        "setfps",
        (_choice("fps", "high", "middle", "low"),),
        Reply.OK,
        False,
        "SDK 3.0: video 30/15/5 fps",
        repeatable=True,
    ),
    CommandSpec(
        "setbitrate",
        (Arg("x", ArgKind.INT, 0, 5),),
        Reply.OK,
        False,
        "SDK 3.0: video bit rate 1-5 Mbit/s, 0 auto",
        repeatable=True,
    ),
    CommandSpec(
        "setresolution",
        (_choice("resolution", "high", "low"),),
        Reply.OK,
        False,
        "SDK 3.0: video 720p (high) or 480p (low)",
        repeatable=True,
    ),
    CommandSpec(
        "downvision",
        (Arg("x", ArgKind.INT, 0, 1),),
        Reply.OK,
        False,
        "SDK 3.0: video from the downward camera (1) or the forward one (0)",
        repeatable=True,
    ),
    CommandSpec(
        "speed",
        (Arg("x", ArgKind.INT, 10, 100),),
        Reply.OK,
        False,
        "set speed cm/s (10-100)",
        repeatable=True,
    ),
    CommandSpec(
        "rc",
        (_rc("a"), _rc("b"), _rc("c"), _rc("d")),
        Reply.NONE,
        True,
        "sticks: a left/right, b forward/back, c up/down, d yaw, each -100..100",
    ),
    CommandSpec(
        "wifi",
        (Arg("ssid", ArgKind.TEXT), Arg("pass", ArgKind.TEXT)),
        Reply.OK,
        False,
        "rename the drone's own Wi-Fi",
    ),
    CommandSpec(
        "ap",
        (Arg("ssid", ArgKind.TEXT), Arg("pass", ArgKind.TEXT)),
        Reply.OK,
        False,
        "station mode: join Wi-Fi ssid and reboot (Tello EDU)",
    ),
    *(
        CommandSpec(q, (), Reply.VALUE, False, f"read {q[:-1]}", repeatable=True)
        for q in ("speed?", "battery?", "time?", "wifi?", "sdk?", "sn?")
    ),
]

COMMANDS: dict[str, CommandSpec] = {s.name: s for s in _SPECS}
STRAIGHT_MOVES = frozenset(s.name for s in _SPECS if s.direction is not None)
TURNS: dict[int, str] = {s.turn: s.name for s in _SPECS if s.turn}  # +1: ccw, -1: cw
MAX_TEXT_ARG = 32
# Commands that change how the drone is reached (its own access point, or joining another network).
NETWORK_COMMANDS = ("wifi", "ap")


class CommandError(ValueError):
    """A command that the SDK would refuse; the message says why."""


def check_args(name: str, args: tuple[int | str, ...]) -> tuple[int | str, ...]:
    """Validate `args` for command `name` against the SDK ranges; return them normalised."""
    spec = COMMANDS.get(name)
    if spec is None:
        raise CommandError(f"unknown command {name!r}")
    n = len(spec.args)
    if len(args) == n:
        given = spec.args
    elif spec.optional and len(args) == n + len(spec.optional):
        given = spec.args + spec.optional
    else:
        counts = f"{n} or {n + len(spec.optional)}" if spec.optional else f"{n}"
        raise CommandError(f"{name} takes {counts} argument(s), got {len(args)}")
    out: list[int | str] = []
    for arg, value in zip(given, args):
        if arg.kind is ArgKind.INT:
            if isinstance(value, bool) or not isinstance(value, int):
                raise CommandError(f"{name}: {arg.name} must be an integer, got {value!r}")
            if not arg.lo <= value <= arg.hi:
                raise CommandError(f"{name}: {arg.name}={value} out of range {arg.lo}..{arg.hi}")
        elif arg.kind is ArgKind.CHOICE:
            if value not in arg.choices:
                raise CommandError(
                    f"{name}: {arg.name} must be one of {' '.join(arg.choices)}, got {value!r}"
                )
        else:
            if (
                not isinstance(value, str)
                or not value
                or len(value) > MAX_TEXT_ARG
                or not value.isprintable()
                or " " in value
            ):
                raise CommandError(f"{name}: {arg.name} must be a short word without spaces")
        out.append(value)
    if name in ("go", "jump") and all(-20 <= int(v) <= 20 for v in out[:3]):
        raise CommandError(f"{name}: x, y and z may not all be within -20..20")
    if name == "curve":
        _check_curve(out)
    return tuple(out)


def pads_of(name: str, args: tuple[int | str, ...]) -> list[str]:
    """The mission pads a command names, in order (`go`/`curve`: mid; `jump`: mid1, mid2); [] for none."""
    spec = COMMANDS.get(name)
    if spec is None:
        return []
    return [str(value) for arg, value in zip(spec.args + spec.optional, args) if arg.choices == MID_CHOICES]


def pad_of(name: str, args: tuple[int | str, ...]) -> str | None:
    """The mission pad a command is flown against (`jump`: the first), None for the drone's own frame."""
    pads = pads_of(name, args)
    return pads[0] if pads else None


def _check_curve(a: list[int | str]) -> None:
    p1 = [float(v) for v in a[0:3]]
    p2 = [float(v) for v in a[3:6]]
    if all(-20 <= v <= 20 for v in p1) or all(-20 <= v <= 20 for v in p2):
        raise CommandError("curve: neither point may lie within -20..20 on every axis")
    if len(a) == 8:
        return  # in a pad's frame the arc starts where the drone is: only the drone can check its radius
    r = arc_radius_cm((0.0, 0.0, 0.0), tuple(p1), tuple(p2))
    if r is None or not 50.0 <= r <= 1000.0:
        raise CommandError("curve: the arc through the points must have a radius of 0.5-10 m")


def arc_radius_cm(a: tuple[float, ...], b: tuple[float, ...], c: tuple[float, ...]) -> float | None:
    """Radius of the circle through three points, None if they are collinear."""
    ab = math.dist(a, b)
    bc = math.dist(b, c)
    ca = math.dist(c, a)
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    cross = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    area2 = math.sqrt(sum(x * x for x in cross))
    if area2 < 1e-9:
        return None
    return ab * bc * ca / (2.0 * area2)


def parse_args_text(name: str, words: list[str]) -> tuple[int | str, ...]:
    """Type the words after a command name as the SDK table says: integers for INT arguments, else text."""
    spec = COMMANDS.get(name)
    kinds = [a.kind for a in spec.args + spec.optional] if spec else []
    out: list[int | str] = []
    for k, w in enumerate(words):
        if k < len(kinds) and kinds[k] is not ArgKind.INT:
            out.append(w)
            continue
        try:
            out.append(int(w))
        except ValueError:
            out.append(w)
    return tuple(out)


def to_text(name: str, args: tuple[int | str, ...]) -> str:
    return " ".join([name, *(str(a) for a in args)])


# ---- state datagram -------------------------------------------------------

STATE_INT_FIELDS = ("pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat", "time")
STATE_FLOAT_FIELDS = ("baro", "agx", "agy", "agz")
MISSION_PAD_FIELDS = ("mid", "x", "y", "z")
MPRY_FIELDS = ("mpry_pitch", "mpry_roll", "mpry_yaw")  # the three numbers of `mpry:p,r,y`
# What the prefix says with detection off, and with detection on but no pad seen.
PAD_OFF = {"mid": -2, "x": -200, "y": -200, "z": -200}
PAD_NONE = {"mid": -1, "x": -100, "y": -100, "z": -100}
STATE_FIELDS = STATE_INT_FIELDS + STATE_FLOAT_FIELDS
# The fields' order in the datagram, and in common.models.StateFrame.
STATE_ORDER = (*STATE_INT_FIELDS[:-1], "baro", "time", "agx", "agy", "agz")
STATE_FIELDS_SET = frozenset(STATE_FIELDS)
MAX_STATE_DATAGRAM = 1024

# Plausible bounds of each field: a value outside is reported, not published as truth.
STATE_BOUNDS: dict[str, tuple[float, float]] = {
    "pitch": (-180, 180),
    "roll": (-180, 180),
    "yaw": (-180, 180),
    "vgx": (-1000, 1000),
    "vgy": (-1000, 1000),
    "vgz": (-1000, 1000),
    "templ": (-40, 150),
    "temph": (-40, 150),
    "tof": (0, 10000),
    "h": (-1000, 10000),
    "bat": (0, 100),
    "time": (0, 100000),
    "baro": (-1000, 10000),
    "agx": (-20000, 20000),
    "agy": (-20000, 20000),
    "agz": (-20000, 20000),
}


class StateParseError(ValueError):
    """A datagram that is not a Tello state line."""


_KNOWN_STATE_KEYS = frozenset(STATE_FIELDS + MISSION_PAD_FIELDS)
# (name, low, high, integer?) of each state field, in STATE_ORDER.
_STATE_CLAMPS = tuple((f, *STATE_BOUNDS[f], f in STATE_INT_FIELDS) for f in STATE_ORDER)
_PAD_IDS = frozenset((-2, -1, *range(1, 9)))

StateValue = int | float | tuple[int, int, int] | tuple[str, ...] | None


def parse_state_text(data: bytes) -> dict[str, float]:
    """Parse `key:value;` pairs of a state datagram into numbers; unknown keys are ignored.

    Raises StateParseError when the datagram is not text, is too long, or lacks
    a field of the SDK 2.0 state (mission-pad fields are optional).
    """
    if len(data) > MAX_STATE_DATAGRAM:
        raise StateParseError(f"state datagram too long ({len(data)} bytes)")
    try:
        text = data.decode("ascii").strip()
    except UnicodeDecodeError as exc:
        raise StateParseError("state datagram is not ASCII text") from exc
    values: dict[str, float] = {}
    known, isfinite = _KNOWN_STATE_KEYS, math.isfinite
    for pair in text.split(";"):
        if not pair:
            continue
        key, sep, raw = pair.partition(":")
        if not sep:
            raise StateParseError(f"malformed pair {pair[:20]!r}")
        if key in known:
            try:
                number = float(raw)
            except ValueError as exc:
                raise StateParseError(f"{key}: not a number: {raw[:20]!r}") from exc
            if not isfinite(number):
                raise StateParseError(f"{key}: not a finite number")
            values[key] = number
        elif key == "mpry":
            _parse_mpry(raw, values)
    if len(values.keys() & STATE_FIELDS_SET) != len(STATE_FIELDS):
        missing = [f for f in STATE_FIELDS if f not in values]
        raise StateParseError(f"missing field(s): {', '.join(missing)}")
    return values


def _parse_mpry(raw: str, values: dict[str, float]) -> None:
    numbers = raw.split(",")
    if len(numbers) != 3:
        raise StateParseError(f"mpry: three numbers expected, got {raw[:20]!r}")
    for name, number in zip(MPRY_FIELDS, numbers):
        try:
            v = float(number)
        except ValueError as exc:
            raise StateParseError(f"mpry: not a number: {raw[:20]!r}") from exc
        if not math.isfinite(v):
            raise StateParseError("mpry: not a finite number")
        values[name] = v


def _cm(v: float) -> int:
    return int(round(min(max(v, -10000.0), 10000.0)))


def state_fields(data: bytes) -> dict[str, StateValue]:
    """The values of a StateFrame (common.models) from one state datagram, in its fields' order.

    A value outside the plausible bounds (STATE_BOUNDS) is clamped to them and
    named in `out_of_range`, so that a consumer never integrates a glitch
    unwarned. Integer fields are rounded; the mission-pad fields are None
    unless the drone sent a valid pad prefix. Raises StateParseError.
    """
    values = parse_state_text(data)
    out: dict[str, StateValue] = {}
    out_of_range: list[str] = []
    for name, lo, hi, integer in _STATE_CLAMPS:
        v = values[name]
        if not lo <= v <= hi:
            out_of_range.append(name)
            v = float(min(max(v, lo), hi))
        out[name] = int(round(v)) if integer else v
    mid = values.get("mid")
    if mid is not None and mid in _PAD_IDS and "x" in values and "y" in values and "z" in values:
        out["mid"] = int(mid)
        out["pad_x"] = _cm(values["x"])
        out["pad_y"] = _cm(values["y"])
        out["pad_z"] = _cm(values["z"])
        p, r, y = (values.get(f) for f in MPRY_FIELDS)
        out["mpry"] = None if p is None or r is None or y is None else (_cm(p), _cm(r), _cm(y))
    else:
        out["mid"] = out["pad_x"] = out["pad_y"] = out["pad_z"] = out["mpry"] = None
    if len(out_of_range) > 1:  # named in STATE_FIELDS' order, as ever
        out_of_range.sort(key=STATE_FIELDS.index)
    out["out_of_range"] = tuple(out_of_range)
    return out


def format_state_text(values: dict[str, float], mission_pad: bool = False) -> bytes:
    """The exact SDK text of one state datagram (integers where the drone sends integers).

    With `mission_pad` (a Tello EDU) the pad prefix comes first, from the values' mission-pad
    fields; without them it says detection is off.
    """
    rounded = [round(values[f]) for f in STATE_INT_FIELDS[:-1]]
    text = _STATE_TEXT % (
        *rounded,
        values["baro"],
        values["time"],
        values["agx"],
        values["agy"],
        values["agz"],
    )
    if not mission_pad:
        return text.encode("ascii")
    pad = "".join(f"{f}:{int(round(values.get(f, PAD_OFF[f])))};" for f in MISSION_PAD_FIELDS)
    mpry = ",".join(str(int(round(values.get(f, 0)))) for f in MPRY_FIELDS)
    return f"{pad}mpry:{mpry};{text}".encode("ascii")


# One format for a state datagram's fields: a simulated fleet formats thousands a second, and
# sixteen f-strings joined cost about three times this. `%d` of round(): integers as the drone
# rounds them; of `time`: truncated, as int() does.
_STATE_TEXT = (
    "".join(f"{f}:%d;" for f in STATE_INT_FIELDS[:-1]) + "baro:%.2f;time:%d;agx:%.2f;agy:%.2f;agz:%.2f;\r\n"
)
