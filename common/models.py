"""Message models: every payload on the wire is one of these, encoded by common.codec.

Field names are part of the contract (docs/design.md, "Fields"): tests and
clients rely on them. Units: state frames keep the SDK's units; poses and
sim truth are SI in the REP-103 world frame (x forward, y left, z up, yaw
counter-clockwise positive, degrees).
"""

from __future__ import annotations

import numbers
from enum import Enum
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    field_validator,
    model_validator,
)

from common import sdk


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _OpenMsg(BaseModel):
    """A stream message that tolerates fields added by newer peers."""

    model_config = ConfigDict(extra="ignore")


MAX_CMD_CHARS = 16
MAX_SOURCE_CHARS = 64
MAX_TOKEN_CHARS = 64


def _sdk_arg(value: object) -> object:
    """An SDK argument as given: an integer of any integral type (a numpy one too), or a word."""
    if isinstance(value, bool):
        raise ValueError(f"an SDK argument is an integer or a word, not {value!r}")
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, str):
        return value
    raise ValueError(f"an SDK argument is an integer or a word, not {value!r} ({type(value).__name__})")


SdkArg = Annotated[StrictInt | StrictStr, BeforeValidator(_sdk_arg)]


class Command(_Msg):
    """One SDK command, validated against the SDK ranges (common.sdk)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cmd: str = Field(max_length=MAX_CMD_CHARS)
    # JSON's and msgpack's true is not the integer 1 (`cw [true]` must not fly `cw 1`), nor 50.0.
    args: tuple[SdkArg, ...] = ()
    source: str | None = Field(default=None, max_length=MAX_SOURCE_CHARS)
    token: StrictStr | StrictInt | None = None

    @field_validator("args", mode="before")
    @classmethod
    def _args_as_tuple(cls, v: object) -> object:
        if isinstance(v, list):
            return tuple(v)
        return v

    @field_validator("token")
    @classmethod
    def _short_token(cls, v: str | int | None) -> str | int | None:
        if isinstance(v, str) and len(v) > MAX_TOKEN_CHARS:
            raise ValueError(f"token longer than {MAX_TOKEN_CHARS} characters")
        return v

    @model_validator(mode="after")
    def _sdk_ranges(self) -> Command:
        try:
            checked = sdk.check_args(self.cmd, self.args)
        except sdk.CommandError as exc:
            raise ValueError(str(exc)) from None
        object.__setattr__(self, "args", checked)
        return self

    @property
    def spec(self) -> sdk.CommandSpec:
        return sdk.COMMANDS[self.cmd]

    @property
    def answered(self) -> bool:
        return self.spec.reply is not sdk.Reply.NONE

    def sdk_text(self) -> str:
        """The datagram text sent to the drone, e.g. `forward 50`."""
        return sdk.to_text(self.cmd, self.args)

    @classmethod
    def from_text(cls, text: str, source: str | None = None, token: str | int | None = None) -> Command:
        words = text.strip().split()
        if not words:
            raise ValueError("empty command")
        name = words[0].lower()
        return cls(cmd=name, args=sdk.parse_args_text(name, words[1:]), source=source, token=token)


class StateFrame(_OpenMsg):
    """One SDK state datagram, parsed, with the driver's receive time and sequence number."""

    id: str
    seq: int
    recv_time: float  # Unix time, s, when the driver received the datagram
    pitch: int
    roll: int
    yaw: int  # deg, clockwise positive (the Tello's own convention)
    vgx: int
    vgy: int
    vgz: int
    templ: int
    temph: int
    tof: int  # cm
    h: int  # cm
    bat: int  # %
    baro: float
    time: int  # motor-on time, s
    agx: float
    agy: float
    agz: float
    # Mission pads (a Tello EDU's prefix; None when the drone sends none): `mid` -2 with detection
    # off, -1 with no pad seen, else the pad seen 1..8; then the drone's position in that pad's frame
    # (cm; x along the pad's rocket, y to its left, z up; -200 off, -100 none seen) and its pitch,
    # roll and yaw relative to the pad (deg, the Tello's own signs: yaw clockwise positive).
    mid: int | None = None
    pad_x: int | None = None
    pad_y: int | None = None
    pad_z: int | None = None
    mpry: tuple[int, int, int] | None = None
    out_of_range: tuple[str, ...] = ()  # fields whose values lie outside sdk.STATE_BOUNDS

    @classmethod
    def from_datagram(cls, drone_id: str, seq: int, recv_time: float, data: bytes) -> StateFrame:
        """Parse one SDK state datagram (sdk.state_fields: out-of-range values clamped and named in
        `out_of_range`); raises sdk.StateParseError if it is not one."""
        return cls.model_validate(
            {"id": drone_id, "seq": seq, "recv_time": recv_time, **sdk.state_fields(data)}
        )


class FlightState(str, Enum):
    UNKNOWN = "Unknown"
    STANDBY = "Standby"
    HOVERING = "Hovering"
    TAKING_OFF = "TakingOff"
    LANDING = "Landing"
    MOVING_FORWARDS = "MovingForwards"
    MOVING_BACKWARDS = "MovingBackwards"
    MOVING_LEFT = "MovingLeft"
    MOVING_RIGHT = "MovingRight"
    ROTATING_CW = "RotatingClockwise"
    ROTATING_CCW = "RotatingCounterClockwise"
    RISING = "Rising"
    SINKING = "Sinking"


class _Kinematics(_OpenMsg):
    """Where a drone is and how it moves: world frame (REP-103), metres, m/s, degrees CCW."""

    id: str
    t: float  # Unix time, s
    x: float
    y: float
    z: float
    yaw: float
    vx: float
    vy: float
    vz: float


class Pose(_Kinematics):
    """The twin's estimate: published on tello/<id>/twin/pose and answered to z_get."""

    flight_state: FlightState
    stale: bool
    uncertainty: float = 0.0  # 1-sigma horizontal position uncertainty, m
    battery: int | None = None
    seq: int | None = None  # sequence number of the state frame behind this pose
    fix_age_s: float | None = None  # s since the last mission-pad fix fused into the pose, None if none
    # With a map (docs/map.md): m to the fence's nearest side, floor or ceiling (negative outside),
    # m to the nearest obstacle (0 inside) and its id.
    fence_distance: float | None = None
    obstacle_distance: float | None = None
    obstacle: str | None = None


class Collision(_OpenMsg):
    """A simulated drone touched an obstacle or a wall of the map (docs/map.md)."""

    t: float  # Unix time, s
    what: str  # `obstacle <id>`, `wall` or `ceiling`
    speed: float  # m/s at the moment of the hit
    crashed: bool  # a hard hit: motors off, the drone fell


class ReceivedCommand(_OpenMsg):
    """One command datagram as a simulated drone received it (a field of SimTruth)."""

    seq: int  # per drone, 1 for the first datagram since the sim started: a jump means truths were lost
    t: float  # arrival, s: the kernel's receive time (Unix) at the UDP edge; compare only differences
    text: str


class SimTruth(_Kinematics):
    """Ground truth of a simulated drone (tello/<id>/sim/truth)."""

    flying: bool
    battery: float
    flight_state: FlightState = FlightState.UNKNOWN  # what the sim is doing, in the twin's vocabulary
    collision: Collision | None = None  # the last collision since the last takeoff
    # What the drone received since its previous truth (optional, so older payloads still decode):
    # what the driver sent, not what it meant to, for the chaos soak's pacing and no-repeat checks.
    received: tuple[ReceivedCommand, ...] = ()


class SimFaults(_Msg):
    """Fault injection for one simulated drone. A put merges its fields; `clear` resets all first.

    Unset fields (None) keep their current value.
    """

    clear: bool = False
    drop_replies: float | None = Field(default=None, ge=0.0, le=1.0)  # probability; 1.0 drops all
    reply_delay_s: float | None = Field(default=None, ge=0.0, le=60.0)
    error_replies: bool | None = None  # answer `error` to every flight command
    state_stream: bool | None = None  # False stops the state datagrams
    battery: float | None = Field(default=None, ge=0.0, le=100.0)  # set the battery level now
    latency_s: float | None = Field(default=None, ge=0.0, le=10.0)  # added to replies and state
    link_cut: bool | None = None  # nothing in, nothing out
    drift: tuple[float, float] | None = None  # horizontal wind, world frame, m/s

    @field_validator("drop_replies", mode="before")
    @classmethod
    def _bool_is_all_or_nothing(cls, v: object) -> object:
        if isinstance(v, bool):
            return 1.0 if v else 0.0
        return v


EventType = Literal[
    "accepted",
    "rejected",
    "sent",
    "answered",
    "retried",
    "failed",
    "failsafe",
    "battery",
    "link",
    "stale",
    "fresh",
    "controller",
    "recording",
    "rrn",
    "guard",
    "info",
]


class Event(_OpenMsg):
    """An outcome or alarm on tello/<id>/events."""

    type: EventType
    id: str
    t: float
    cmd: str | None = None  # SDK text of the command concerned
    reason: str | None = None
    reply: str | None = None
    token: str | int | None = None
    source: str | None = None
    action: str | None = None  # fail-safe action taken: hover, land, ...
    rtt_ms: float | None = None
    attempt: int | None = None
    level: int | None = None  # battery %, for battery events
    state: str | None = None  # link state or similar, for link events


class VideoFrame(_OpenMsg):
    """One H.264 access unit (a coded frame, Annex-B) of the drone's camera, on tello/<id>/video."""

    id: str
    seq: int  # per drone, +1 per published access unit: a jump means frames were lost
    recv_time: float  # Unix time, s, when the frame's last datagram arrived (the kernel's stamp)
    key: bool  # an IDR frame with SPS and PPS in front: a decoder can start here
    data: bytes


class VideoHealth(_OpenMsg):
    """The camera stream as the driver receives it (a field of DriverStatus)."""

    fps: float  # access units per second over the last 2 s
    kbps: float
    frames: int  # access units published
    key_frames: int
    gaps: int  # losses detected (each one waits for the next key frame)
    dropped: int  # access units not published while waiting for a key frame
    age: float | None  # s since the last access unit, None if none yet
    foreign_datagrams: int = 0  # video datagrams from an address other than the drone's
    # The driver's own share, over the last access units: the kernel's arrival stamp of the
    # datagram that completed one -> its put on tello/<id>/video returned (ms); None before any.
    publish_ms_p50: float | None = None
    publish_ms_p99: float | None = None


LinkState = Literal["connecting", "up", "lost"]


class DriverStatus(_OpenMsg):
    """Answer of tello/<id>/driver/status."""

    id: str
    t: float
    link: LinkState
    state_age: float | None  # s since the last state frame, None if none yet
    queue: int
    battery: int | None
    flying: bool
    last_cmd: str | None
    last_reply: str | None
    controllers: tuple[str, ...] = ()
    rejected: int = 0
    retried: int = 0
    failed: int = 0
    foreign_datagrams: int = 0  # state datagrams from an address other than the drone's
    interface: str | None = None  # the network interface the drone's sockets are bound to, if any
    wrong_interface: int = 0  # datagrams for the drone's sockets that came in on another interface (dropped)
    failsafe: str | None = None  # reason of the fail-safe landing in progress, if any
    video: VideoHealth | None = None  # None until the first video datagram


RrnState = Literal["idle", "recording", "repeating", "aborted", "done", "refused"]


class RrnStatus(_OpenMsg):
    """Record-and-repeat status, streamed and answered on tello/<id>/rrn/status."""

    id: str
    t: float
    state: RrnState
    route: str | None = None
    mode: Literal["open", "closed"] | None = None
    step: int | None = None  # 0-based index of the current (or aborting) command
    steps: int | None = None
    deviation: float | None = None  # m, twin pose vs recorded pose at the current step
    reason: str | None = None


MissionState = Literal["idle", "running", "done", "aborted", "refused"]


class MissionStatus(_OpenMsg):
    """A fleet mission's progress, streamed and answered on tello/fleet/mission/status."""

    t: float
    state: MissionState
    name: str | None = None
    run: int = 0  # +1 per mission started by this service
    drones: tuple[str, ...] = ()
    step: int | None = None  # 0 = the takeoff, 1..steps the mission's steps, steps + 1 = the landing
    steps: int | None = None
    step_name: str | None = None  # `takeoff`, `step 2`, `formation triangle`, `land`
    started: float | None = None  # Unix time, s, the takeoff was sent
    reason: str | None = None  # why it stopped (aborted) or did not start (refused)


class RoutePoint(_OpenMsg):
    """A pose of a route in the world frame: m, m, m, deg counter-clockwise."""

    x: float
    y: float
    z: float
    yaw: float


class RrnRoute(_OpenMsg):
    """The route rrn is repeating or recording, as that drone flies it, on tello/<id>/rrn/route.

    `points` are the start pose, the pose recorded with each step and the end pose, in the world
    frame of the drone named by `id` (a route repeated from where another drone stands is moved
    there first). `target` indexes `points`: the pose the repeat checks next, None while recording
    or when nothing runs. An idle rrn publishes no points.
    """

    id: str
    t: float
    state: RrnState
    route: str | None = None
    points: list[RoutePoint] = Field(default_factory=list)
    target: int | None = None
    validation_radius: float = Field(ge=0.0)  # m: a repeat aborts to a hover beyond it from its target

    @model_validator(mode="after")
    def _target_is_a_point(self) -> RrnRoute:
        if self.target is not None and not 0 <= self.target < len(self.points):
            raise ValueError(f"target {self.target} is not one of the {len(self.points)} points")
        return self
