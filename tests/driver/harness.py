"""Drives services.driver.safety tick by tick with a fake clock, recording datagrams and events."""

from __future__ import annotations

from dataclasses import dataclass, field

from common.models import Command, Event
from services.driver.safety import Action, DroneSafety, Limits, Send

TICK = 0.01


@dataclass
class Harness:
    limits: Limits = field(default_factory=Limits)
    now: float = 100.0
    sent: list[tuple[float, str]] = field(default_factory=list)
    notes: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.safety = DroneSafety(self.limits, "1")

    def take(self, actions: list[Action]) -> list[Action]:
        for a in actions:
            if isinstance(a, Send):
                self.sent.append((self.now, a.text))
            else:
                self.notes.append(a)
        return actions

    def advance(self, seconds: float) -> None:
        end = self.now + seconds
        while self.now < end - 1e-9:
            self.now = round(self.now + TICK, 6)
            self.take(self.safety.tick(self.now))

    @classmethod
    def flying(cls, limits: Limits | None = None, pilot: str | None = None) -> Harness:
        """A drone up and flying (`fly`), with `pilot`'s controller token from the start if given."""
        h = cls(limits or Limits())
        if pilot is not None:
            h.controllers(pilot)
        h.fly()
        return h

    def cmd(self, text: str, token: str | int | None = None, wait: float = 0.0) -> list[Action]:
        """Submit `text`, then advance `wait` s; the submission's own actions."""
        actions = self.take(self.safety.submit(Command.from_text(text, token=token), self.now))
        if wait:
            self.advance(wait)
        return actions

    def payload(self, data: bytes) -> list[Action]:
        return self.take(self.safety.submit_payload(data, self.now))

    def reply(self, text: str = "ok") -> list[Action]:
        return self.take(self.safety.on_reply(text, self.now))

    def state(self, h: int = 0, bat: int = 80) -> list[Action]:
        return self.take(self.safety.on_state(bat, h, self.now))

    def controllers(self, *names: str) -> list[Action]:
        return self.take(self.safety.set_controllers(frozenset(names), self.now))

    def texts(self, since: float = -1.0) -> list[str]:
        return [t for when, t in self.sent if when > since]

    def last_sent(self) -> str | None:
        return self.sent[-1][1] if self.sent else None

    def of(self, kind: str) -> list[Event]:
        return [n for n in self.notes if n.type == kind]

    def connect(self) -> None:
        """Tick until `command` is sent and answer it: link up."""
        self.advance(TICK)
        assert self.last_sent() == "command"
        self.reply("ok")
        assert self.safety.sched.link == "up"

    def fly(self) -> None:
        """Link up, take off (answered), state at 80 cm."""
        self.connect()
        self.cmd("takeoff")
        self.advance(0.2)
        assert self.last_sent() == "takeoff"
        self.state(h=40)
        self.reply("ok")
        self.state(h=80)
        assert self.safety.fs.flying

    def answer_until_quiet(self, seconds: float, reply: str = "ok", h: int = 80) -> None:
        """Advance, answering every answered command at once and streaming state at 10 Hz."""
        end = self.now + seconds
        next_state = self.now
        while self.now < end - 1e-9:
            before = len(self.sent)
            self.advance(TICK)
            if self.now >= next_state:
                next_state += 0.1
                self.state(h=h)
            if len(self.sent) > before and self.safety.sched.inflight is not None:
                self.reply("battery?" in self.sent[-1][1] and "80" or reply)
