"""Parsing what arrives on tello/fleet/mission/control: `abort` as text, or a JSON object.

JSON: {"action": "run", "mission": {...}} (the mission file's content, common.missionfile) or
{"action": "abort"}.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from common import codec
from common.missionfile import Mission, MissionError, parse_mission

MAX_CONTROL_BYTES = 256 * 1024


class ControlError(ValueError):
    """A control message that means nothing; the message says what was expected."""


@dataclass(frozen=True)
class Control:
    action: Literal["run", "abort"]
    mission: Mission | None = None  # run: the validated mission


def parse_control(payload: bytes) -> Control:
    try:
        text = codec.control_text(payload, MAX_CONTROL_BYTES)
    except codec.DecodeError as exc:
        raise ControlError(str(exc)) from None
    if text.lower() == "abort":
        return Control("abort")
    if not text.startswith("{"):
        raise ControlError(f"unknown control {text[:20]!r}: expected abort or a JSON object")
    try:
        obj = codec.control_object(text, ("action", "mission"))
    except codec.DecodeError as exc:
        raise ControlError(str(exc)) from None
    action = obj.get("action")
    if action == "abort":
        return Control("abort")
    if action != "run":
        raise ControlError(f"action must be run or abort, got {str(action)[:20]!r}")
    try:
        return Control("run", parse_mission(obj.get("mission"), "mission"))
    except MissionError as exc:
        raise ControlError(str(exc)) from None
