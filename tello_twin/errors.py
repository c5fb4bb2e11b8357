"""The errors a call can end in: one base class, one subclass per way a command can end badly.

Every error carries the drone id, the SDK text of the command and the
driver's reason, word for word, so that a script can log or match it.
"""

from __future__ import annotations

from common.outcome import Outcome


class TelloTwinError(Exception):
    """A command did not end with the drone's answer."""

    def __init__(self, drone_id: str, cmd: str | None, reason: str):
        self.drone_id = drone_id
        self.cmd = cmd
        self.reason = reason
        super().__init__(f"drone {drone_id}: {cmd}: {reason}" if cmd else f"drone {drone_id}: {reason}")


class CommandRejected(TelloTwinError):
    """Refused before it reached the drone: invalid, or the driver's policy (queue full, wifi, ...)."""


class CommandFailed(TelloTwinError):
    """Reached the driver but did not succeed: an `error` answer, superseded, outcome unknown, ..."""


class FailsafeInProgress(TelloTwinError):
    """Refused or discarded because a fail-safe (hover or landing) has taken the drone over."""


class LinkLost(TelloTwinError):
    """The driver has lost the drone's link (no answer after its tries), so the command cannot run."""


class NoDriver(TelloTwinError):
    """No driver serves this drone (its liveliness token tello/<id>/alive/driver is absent)."""


class CommandTimeout(TelloTwinError):
    """No outcome arrived in time (the driver reports every outcome, so this means it or the router stalled)."""


_BY_KIND: dict[str, type[TelloTwinError]] = {
    "rejected": CommandRejected,
    "failed": CommandFailed,
    "failsafe": FailsafeInProgress,
    "link_lost": LinkLost,
}


def error_for(drone_id: str, cmd: str, outcome: Outcome) -> TelloTwinError:
    """The error for an outcome that is not `done`."""
    return _BY_KIND[outcome.kind](drone_id, outcome.event.cmd or cmd, outcome.reason or outcome.kind)
