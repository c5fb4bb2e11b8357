"""The scheduler of one drone's link: queue, pacing, the command in flight, re-sends, probes, link state.

Its rules are stated in services/driver/safety.py ("theory of operation");
this module keeps them and knows nothing of the fail-safes, which ask it for
a hover or a landing through `make_urgent`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from common import sdk
from common.models import Event, LinkState
from common.timeouts import answer_timeout
from services.driver.jobs import DRIVER, Events, Job, driver_job, is_answer, soonest_answer_s
from services.driver.limits import Limits


@dataclass(frozen=True)
class Send:
    """A datagram for the drone."""

    text: str


Action = Send | Event


@dataclass
class Scheduler:
    limits: Limits
    ev: Events
    link: LinkState = "connecting"
    queue: deque[Job] = field(default_factory=deque)
    rc: Job | None = None
    urgent: Job | None = None
    inflight: Job | None = None
    # A command whose answer was late and that must not be repeated: the probe decides how it is reported.
    unanswered: Job | None = None
    # Until then the `ok` of such a command, given up on, may still come (the drone may still be
    # flying it): one `ok` sooner than the next move can have been flown is that one, not the move's.
    owed_ok_until: float = -math.inf
    last_send: float = -math.inf
    last_was_rc: bool = False  # a queued command gets every other slot of a continuous rc stream
    last_rx: float = -math.inf
    next_connect: float = -math.inf
    next_lost_land: float = -math.inf
    speed_cm_s: float = 0.0
    last_cmd: str | None = None
    last_reply: str | None = None
    retried: int = 0
    failed: int = 0

    def __post_init__(self) -> None:
        self.speed_cm_s = self.limits.move_speed_cm_s
        self._times = self.limits.answer_times()

    @property
    def waiting(self) -> int:
        return len(self.queue) + (self.rc is not None) + (self.urgent is not None)

    def working_for_a_client(self) -> bool:
        """A client's command is in flight, waiting, or being probed for."""
        if self.queue or self.rc is not None or self.unanswered is not None:
            return True
        return any(job is not None and not job.internal for job in (self.urgent, self.inflight))

    def landing(self) -> bool:
        """A `land` is next or in flight."""
        return any(job is not None and job.name == "land" for job in (self.urgent, self.inflight))

    # ---- placing commands --------------------------------------------------

    def enqueue(self, job: Job, out: list[Action]) -> None:
        if job.name == "rc":
            if self.rc is not None:
                self.fail(self.rc, "replaced by a newer rc", out)
            self.rc = job
        else:
            self.queue.append(job)

    def make_urgent(self, job: Job, out: list[Action]) -> None:
        """Next out, ahead of the queue (which is discarded) and of the command in flight."""
        self.flush(f"superseded by {job.name}", out)
        if self.urgent is not None:
            if self.urgent.name == "land" and job.name == "stop":
                self.fail(job, "superseded by land", out)
                return
            self.fail(self.urgent, f"superseded by {job.name}", out)
        self.urgent = job

    def emergency(self, job: Job, now: float, out: list[Action]) -> None:
        """Sent at once, bypassing pacing: the motors stop, the drone falls."""
        self.flush("superseded by emergency", out)
        if self.inflight is not None:
            self.fail(self.inflight, "superseded by emergency", out)
            self.inflight = None
        self.give_up("superseded by emergency", out)
        if self.urgent is not None:
            self.fail(self.urgent, "superseded by emergency", out)
        self.urgent = None
        self.send(job, now, out)

    def flush(self, reason: str, out: list[Action]) -> None:
        while self.queue:
            self.fail(self.queue.popleft(), reason, out)
        if self.rc is not None:
            self.fail(self.rc, reason, out)
            self.rc = None

    def fail(self, job: Job, reason: str, out: list[Action]) -> None:
        if not job.internal:
            self.failed += 1
        out.append(self.ev.of("failed", job, reason=reason))

    def give_up(self, verdict: str, out: list[Action]) -> None:
        """Report the unanswered command: sending it again could fly it twice, so its outcome stays unknown."""
        job, self.unanswered = self.unanswered, None
        if job is None:
            return
        timeout = job.timeout or 0.0
        if job.command.spec.reply is not sdk.Reply.VALUE:
            self.owed_ok_until = job.last_sent + 2.0 * timeout
        reason = f"no answer within {timeout:.1f} s; not repeated, outcome unknown ({verdict})"
        self.fail(job, reason, out)

    # ---- what the drone says -----------------------------------------------

    def answer(self, reply: str, now: float, out: list[Action]) -> Job | None:
        """A reply from the drone: the job it answers, or None (a late answer to a superseded command)."""
        self.last_rx = now
        self.last_reply = reply
        if self.link == "lost":
            self.link = "up"
            out.append(self.ev.of("link", state="up", reason="drone answers again"))
        job = self.inflight
        owed = now < self.owed_ok_until and reply.lower() == "ok"
        if owed and (
            job is None
            or not is_answer(job, reply)
            or now - job.last_sent < soonest_answer_s(job, self.speed_cm_s)
        ):
            self.owed_ok_until = -math.inf  # the late `ok` of the command given up on: it has come
            return None
        if job is None or not is_answer(job, reply):
            return None
        self.inflight = None
        self.give_up("the link is up", out)  # a reply while probing is the probe's: the drone hears us
        rtt_ms = round((now - job.last_sent) * 1000.0, 1)
        out.append(self.ev.of("answered", job, reply=reply, rtt_ms=rtt_ms, attempt=job.attempt))
        if job.name == "command" and not reply.lower().startswith("error") and self.link == "connecting":
            self.link = "up"
            out.append(self.ev.of("link", state="up", reason="drone answered command"))
        return job

    # ---- time --------------------------------------------------------------

    def expire(self, now: float, out: list[Action]) -> bool:
        """The command in flight past its deadline: re-send, probe or give up. True when the link is lost."""
        if self.link == "connecting" and (self.queue or self.rc is not None):
            self._expire_waiting(now, out)
        job = self.inflight
        if job is not None and self.link == "lost" and not job.resend and now >= job.deadline:
            # Sent while the link was lost (an emergency): its tries go out, then it ends.
            if job.repeatable and job.attempt < self.limits.tries:
                job.resend = True
            else:
                self.inflight = None
                self.fail(job, f"link lost: no answer after {job.attempt} tries", out)
            return False
        if job is None or job.resend or now < job.deadline:
            return False
        if job.name == "command" and self.link != "up":
            self.inflight = None  # connecting: `command` is re-sent until answered
        elif not job.repeatable:
            self.inflight = None
            self.unanswered = job  # dispatch sends the probe next
        elif job.attempt < self.limits.tries:
            job.resend = True
        else:
            self.inflight = None
            self.fail(job, f"no answer after {job.attempt} tries", out)
            self.give_up("the link is lost", out)
            self.link = "lost"
            out.append(self.ev.of("link", state="lost", reason="link_lost"))
            self.flush("link lost", out)
            if self.urgent is not None:
                self.fail(self.urgent, "link lost", out)
            self.urgent = None
            self.next_lost_land = now
            self.next_connect = now
            return True
        return False

    def _expire_waiting(self, now: float, out: list[Action]) -> None:
        """While the drone has never answered `command`, a queued command ends once the driver's tries of
        `command` (tries x connect_retry_s) have gone unanswered: sent later, a takeoff would fly after
        its caller gave up (a client waits the command's own time and a few seconds more)."""

        bound = self.limits.tries * self.limits.connect_retry_s  # the driver's tries of `command`

        def overdue(job: Job) -> bool:
            if now - job.queued_at < bound:
                return False
            self.fail(job, f"the drone has not answered `command` for {bound:g} s: not sent", out)
            return True

        self.queue = deque(job for job in self.queue if not overdue(job))
        if self.rc is not None and overdue(self.rc):
            self.rc = None

    def dispatch(self, now: float, flying: bool, out: list[Action]) -> Job | None:
        """Send what is due in this pacing slot, if anything; returns the job sent."""
        if now - self.last_send < self.limits.pacing_s - 1e-9:
            return None
        if self.link == "lost":
            late = self.inflight
            if late is not None and late.resend:
                return self._resend(late, now, out)
            self._lost_dispatch(now, flying, out)
            return None
        if self.urgent is not None:
            job, self.urgent = self.urgent, None
            if self.inflight is not None:
                self.fail(self.inflight, f"superseded by {job.name}", out)
            self.give_up(f"superseded by {job.name}", out)
            return self.send(job, now, out)
        late = self.inflight
        if late is not None and late.resend:
            return self._resend(late, now, out)
        if self.unanswered is not None and late is None:
            return self.send(self._probe(), now, out)
        if self.link == "connecting":
            if self.inflight is None and now >= self.next_connect:
                self.next_connect = now + self.limits.connect_retry_s
                return self.send(driver_job("command", self.limits.connect_retry_s), now, out)
            return None
        queue_ready = self.inflight is None and bool(self.queue)
        if self.rc is not None and not (queue_ready and self.last_was_rc):
            rc, self.rc = self.rc, None
            return self.send(rc, now, out)
        if queue_ready:
            return self.send(self.queue.popleft(), now, out)
        if self.inflight is None and now - self.last_send >= self.limits.keepalive_s:
            return self.send(driver_job(self.limits.keepalive_cmd, self.limits.timeout_short_s), now, out)
        return None

    def _resend(self, job: Job, now: float, out: list[Action]) -> Job:
        job.resend = False
        self.retried += 1
        out.append(self.ev.of("retried", job, attempt=job.attempt + 1))
        return self.send(job, now, out)

    def _probe(self) -> Job:
        """The keepalive read, or `battery?` when the keepalive is `rc` (never answered, so it cannot probe)."""
        job = driver_job(self.limits.keepalive_cmd, self.limits.timeout_short_s)
        if not (job.answered and job.repeatable):
            job = driver_job("battery?", self.limits.timeout_short_s)
        return job

    def _lost_dispatch(self, now: float, flying: bool, out: list[Action]) -> None:
        """Link lost: land (fire and forget) while flying and not gone, else try to reconnect."""
        gone = now - self.last_rx >= self.limits.gone_s
        if flying and not gone:
            if now >= self.next_lost_land:
                self.next_lost_land = now + self.limits.land_repeat_s
                self._fire("land", now, out)
        elif now >= self.next_connect:
            self.next_connect = now + self.limits.connect_retry_s
            self._fire("command", now, out)

    def _fire(self, text: str, now: float, out: list[Action]) -> None:
        self.last_send = now
        self.last_cmd = text
        out.append(Send(text))
        out.append(self.ev.of("sent", cmd=text, source=DRIVER, attempt=1))

    def send(self, job: Job, now: float, out: list[Action]) -> Job:
        if job.timeout is None:
            job.timeout = answer_timeout(job.name, job.command.args, self.speed_cm_s, self._times)
        job.attempt += 1
        job.last_sent = now
        self.last_send = now
        self.last_was_rc = job.name == "rc"
        self.last_cmd = job.text
        out.append(Send(job.text))
        out.append(self.ev.of("sent", job, attempt=job.attempt))
        if job.answered:
            job.deadline = now + job.timeout
            self.inflight = job
        return job
