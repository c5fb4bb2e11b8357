"""The outcome of a command, read from the driver's events on tello/<id>/events.

A client puts a command with a token and watches the drone's events for that
token. Rules (the driver's README, "Events"):
- `answered` ends a command: with the drone's reply, or as `failed` when the
  reply is an `error` (the driver's own `failed` for it follows and is ignored);
- `sent` ends a command the drone never answers (`rc`);
- `rejected` and `failed` end it with the driver's reason; `accepted`,
  `sent` of an answered command and `retried` are steps on the way;
- a rejection because a fail-safe landing is under way, and a command
  discarded by a fail-safe's hover or landing (the `failed` events between
  the `failsafe` event and the driver's next `sent`), are `failsafe`;
- a rejection or failure because the link is lost is `link_lost`.

Pure: the caller feeds events in the order they arrived, one tracker per drone.
A caller that waits on few of the events it sees may ask `passes` first, from
an event's type and command text alone, and decode only the events that can
end one of its calls or open a fail-safe window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from common import sdk
from common.models import Event

OutcomeKind = Literal["done", "rejected", "failed", "failsafe", "link_lost"]

FAILSAFE_REJECTION = "fail-safe landing in progress"
LINK_LOST = "link lost"
NO_ANSWER = "no answer after"


@dataclass(frozen=True)
class Outcome:
    token: str | int
    kind: OutcomeKind
    event: Event  # the event that ended the command
    reason: str | None = None

    @property
    def ok(self) -> bool:
        return self.kind == "done"


# The events that can end a tokened command (`sent` only for a command the drone never answers).
_ENDINGS = frozenset({"answered", "sent", "rejected", "failed"})


def _unanswered(cmd_text: object) -> bool:
    """Whether the command in this SDK text is one the drone never answers (rc)."""
    if not cmd_text or not isinstance(cmd_text, str):
        return False
    spec = sdk.COMMANDS.get(cmd_text.split()[0])
    return spec is not None and spec.reply is sdk.Reply.NONE


class OutcomeTracker:
    """Turns one drone's event stream into the outcomes of tokened commands."""

    def __init__(self) -> None:
        self._failsafe: str | None = None  # the fail-safe whose discards are still arriving

    def passes(self, kind: object, cmd: object, waited: bool) -> bool:
        """Whether an event, seen by its type and command text only, ends nothing the caller waits on.

        `waited`: its token is one a call waits on. If it passes, it has been
        taken as feed() would take it, and the caller need not decode it; if not
        (a possible end of a waited call, or a fail-safe), feed() it.
        """
        if kind == "failsafe":
            return False
        if waited and kind in _ENDINGS and (kind != "sent" or _unanswered(cmd)):
            return False
        if kind in ("sent", "accepted"):
            self._failsafe = None
        return True

    def feed(self, event: Event) -> Outcome | None:
        """The outcome this event ends, or None (a step, an alarm, an untokened event)."""
        if event.type == "failsafe":
            if event.action in ("hover", "land"):
                self._failsafe = f"fail-safe {event.action}: {event.reason}"
            return None
        if event.type in ("sent", "accepted"):
            self._failsafe = None
        token = event.token
        if token is None:
            return None
        if event.type == "answered":
            reply = event.reply or ""
            if reply.lower().startswith("error"):
                return Outcome(token, "failed", event, f"drone answered {reply!r}")
            return Outcome(token, "done", event)
        if event.type == "sent" and _unanswered(event.cmd):
            return Outcome(token, "done", event)
        if event.type == "rejected":
            return Outcome(token, _rejection_kind(event.reason or ""), event, event.reason)
        if event.type == "failed":
            reason = event.reason or ""
            if reason.startswith(LINK_LOST) or reason.startswith(NO_ANSWER):
                return Outcome(token, "link_lost", event, reason)
            if self._failsafe is not None:
                return Outcome(token, "failsafe", event, f"{reason} ({self._failsafe})")
            return Outcome(token, "failed", event, reason)
        return None


def _rejection_kind(reason: str) -> OutcomeKind:
    if reason.startswith(FAILSAFE_REJECTION):
        return "failsafe"
    if reason.startswith(LINK_LOST):
        return "link_lost"
    return "rejected"
