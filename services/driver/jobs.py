"""A command on its way to the drone (`Job`), the events that tell its story, and which reply is its answer."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from common import sdk
from common.models import Command, Event, EventType

DRIVER = "driver"  # the `source` of every command the driver sends by itself


@dataclass
class Job:
    """One command and its scheduling: what the SDK says of it comes from the `Command`."""

    command: Command
    # How long each send waits for its answer; None: common.timeouts' rule, worked out when it is
    # first sent, at the speed then in force (a `speed` queued before a move has been answered by then).
    timeout: float | None = None
    queued_at: float = -math.inf  # when it was submitted (monotonic s)
    attempt: int = 0
    last_sent: float = 0.0
    deadline: float = math.inf
    resend: bool = False
    # The datagram's text, built once: its events and its sends read it several times per command.
    text: str = field(init=False)

    def __post_init__(self) -> None:
        self.text = self.command.sdk_text()

    @property
    def name(self) -> str:
        return self.command.cmd

    @property
    def answered(self) -> bool:
        return self.command.answered

    @property
    def repeatable(self) -> bool:
        return self.command.spec.repeatable

    @property
    def internal(self) -> bool:
        return self.command.source == DRIVER


def driver_job(text: str, timeout: float = 1.0) -> Job:
    """A command the driver sends by itself (`command`, the keepalive, a fail-safe `stop` or `land`)."""
    return Job(Command.from_text(text, source=DRIVER), timeout)


def is_answer(job: Job, reply: str) -> bool:
    """Whether `reply` can be the answer to `job` (a value for a read, `ok` for the rest)."""
    word = reply.lower()
    if word.startswith("error"):
        return True
    if job.command.spec.reply is sdk.Reply.VALUE:
        return word != "ok"
    return word == "ok" or word.startswith("ok,")  # `ap`: "OK,drone will reboot in 3s"


# Of the time a move takes at its speed, the share that no real flight of it is quicker than: the
# drone accelerates and brakes, and `speed` is what it flies at most.
SOONEST_SHARE = 0.5


def soonest_answer_s(job: Job, speed_cm_s: float) -> float:
    """How soon after its send the drone can have flown `job` and answered `ok`; 0 where not known
    (a turn's rate, a flip, what does not move)."""
    name, args = job.name, job.command.args
    if name in sdk.STRAIGHT_MOVES:
        return SOONEST_SHARE * float(args[0]) / speed_cm_s
    if name in ("go", "jump"):
        return SOONEST_SHARE * math.hypot(*(float(a) for a in args[:3])) / float(args[3])
    if name == "curve":
        p1, p2 = [float(a) for a in args[0:3]], [float(a) for a in args[3:6]]
        return SOONEST_SHARE * (math.hypot(*p1) + math.dist(p1, p2)) / float(args[6])
    return 0.0


@dataclass(frozen=True)
class Events:
    """Builds one drone's events for tello/<id>/events: its id, the wall clock (injected), the job's fields."""

    drone_id: str
    clock: Callable[[], float] = time.time

    def of(
        self,
        type: EventType,
        job: Job | None = None,
        *,
        cmd: str | None = None,
        token: str | int | None = None,
        reason: str | None = None,
        reply: str | None = None,
        source: str | None = None,
        action: str | None = None,
        rtt_ms: float | None = None,
        attempt: int | None = None,
        level: int | None = None,
        state: str | None = None,
    ) -> Event:
        if job is not None:
            cmd, token, source = job.text, job.command.token, source or job.command.source
        return Event(
            type=type,
            id=self.drone_id,
            t=self.clock(),
            cmd=cmd,
            reason=reason,
            reply=reply,
            token=token,
            source=source,
            action=action,
            rtt_ms=rtt_ms,
            attempt=attempt,
            level=level,
            state=state,
        )
