"""Parsing what arrives on tello/<id>/rrn/control: plain text or a JSON object.

Text: `record [name]`, `stop`, `repeat [<name>|last] [open|closed] [on ID ...]`, `abort`.
JSON: {"action": "repeat", "route": "last", "mode": "closed", "on": ["1", "2"]};
{"action": "record", "route": "name"}.

`on ID ...` repeats this drone's route on each drone named (this one only if it is named), each
from where it stands.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from common import codec
from common.keys import InvalidDroneId, validate_id
from services.rrn.repeat import Mode

Action = Literal["record", "stop", "repeat", "abort"]
ACTIONS: tuple[Action, ...] = ("record", "stop", "repeat", "abort")
MAX_CONTROL_BYTES = 512
MAX_DRONES = 64


class ControlError(ValueError):
    """A control message that means nothing; the message says what was expected."""


@dataclass(frozen=True)
class Control:
    action: Action
    route: str | None = None  # repeat: a route name or "last"; record: an optional name
    mode: Mode | None = None  # repeat: None means the configured default
    on: tuple[str, ...] | None = None  # repeat: the drones that fly the route, each from where it stands


def parse_control(payload: bytes) -> Control:
    try:
        text = codec.control_text(payload, MAX_CONTROL_BYTES)
    except codec.DecodeError as exc:
        raise ControlError(str(exc)) from None
    if text.startswith("{"):
        return _from_json(text)
    words = text.split()
    if not words:
        raise ControlError("empty control message")
    action, rest = words[0].lower(), words[1:]
    if action in ("stop", "abort"):
        if rest:
            raise ControlError(f"{action} takes no arguments")
        return Control(action)  # type: ignore[arg-type]
    if action == "record":
        if len(rest) > 1:
            raise ControlError("usage: record [name]")
        return Control("record", rest[0] if rest else None)
    if action == "repeat":
        on: tuple[str, ...] | None = None
        if "on" in rest:
            at = rest.index("on")
            rest, on = rest[:at], _drones(rest[at + 1 :])
        if len(rest) > 2:
            raise ControlError("usage: repeat [<route>|last] [open|closed] [on ID ...]")
        route = rest[0] if rest else "last"
        mode = rest[1].lower() if len(rest) > 1 else None
        return Control("repeat", route, _mode(mode), on)
    raise ControlError(f"unknown control {action[:20]!r}: expected one of {', '.join(ACTIONS)}")


def _from_json(text: str) -> Control:
    try:
        obj = codec.control_object(text, ("action", "route", "mode", "on"))
    except codec.DecodeError as exc:
        raise ControlError(str(exc)) from None
    action = obj.get("action")
    if action not in ACTIONS:
        raise ControlError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
    route = obj.get("route")
    if route is not None and not isinstance(route, str):
        raise ControlError("route must be a string")
    mode = obj.get("mode")
    if mode is not None and not isinstance(mode, str):
        raise ControlError("mode must be 'open' or 'closed'")
    on = obj.get("on")
    if on is not None and (
        not isinstance(on, list) or not all(isinstance(i, str) for i in on) or action != "repeat"
    ):
        raise ControlError("on must be a list of drone ids, and only with repeat")
    if action == "repeat":
        return Control("repeat", route or "last", _mode(mode), None if on is None else _drones(on))
    return Control(action, route if action == "record" else None)


def _drones(ids: list[str]) -> tuple[str, ...]:
    if not ids:
        raise ControlError("on: name at least one drone id")
    if len(ids) > MAX_DRONES:
        raise ControlError(f"on: at most {MAX_DRONES} drones")
    try:
        valid = [validate_id(i) for i in ids]
    except InvalidDroneId as exc:
        raise ControlError(f"on: {exc}") from None
    if "*" in valid:
        raise ControlError("on: name the drones, not '*'")
    return tuple(dict.fromkeys(valid))


def _mode(mode: str | None) -> Mode | None:
    if mode is None:
        return None
    if mode not in ("open", "closed"):
        raise ControlError(f"mode must be 'open' or 'closed', got {mode[:20]!r}")
    return mode  # type: ignore[return-value]
