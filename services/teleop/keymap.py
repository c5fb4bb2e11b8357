"""The keymap as data: one table of actions and the keys that trigger them, shown in the help panel.

Keys are Textual key names (`w`, `space`, `delete`, `plus`, `tab`, ...).
Config `[teleop.keys]` maps an action name to the keys that replace its
defaults, e.g. `emergency = ["p", "x"]`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Action(str, Enum):
    FORWARD = "forward"
    BACK = "back"
    LEFT = "left"
    RIGHT = "right"
    CW = "cw"
    CCW = "ccw"
    UP = "up"
    DOWN = "down"
    STOP = "stop"
    TAKEOFF = "takeoff"
    LAND = "land"
    EMERGENCY = "emergency"
    BATTERY = "battery"
    RRN_RECORD = "rrn_record"
    RRN_STOP_RECORDING = "rrn_stop_recording"
    RRN_REPEAT = "rrn_repeat"
    RRN_ABORT = "rrn_abort"
    NEXT_DRONE = "next_drone"
    SPEED_UP = "speed_up"
    SPEED_DOWN = "speed_down"
    TOGGLE_MODE = "toggle_mode"
    HELP = "help"
    QUIT = "quit"
    SELECT_DRONE_1 = "drone_1"
    SELECT_DRONE_2 = "drone_2"
    SELECT_DRONE_3 = "drone_3"
    SELECT_DRONE_4 = "drone_4"
    SELECT_DRONE_5 = "drone_5"
    SELECT_DRONE_6 = "drone_6"
    SELECT_DRONE_7 = "drone_7"
    SELECT_DRONE_8 = "drone_8"
    SELECT_DRONE_9 = "drone_9"


MOTIONS = frozenset(
    {Action.FORWARD, Action.BACK, Action.LEFT, Action.RIGHT, Action.CW, Action.CCW, Action.UP, Action.DOWN}
)
SELECT_DRONE = {getattr(Action, f"SELECT_DRONE_{n}"): n - 1 for n in range(1, 10)}


@dataclass(frozen=True)
class Binding:
    action: Action
    keys: tuple[str, ...]
    help: str


DEFAULT_BINDINGS: tuple[Binding, ...] = (
    Binding(Action.FORWARD, ("w",), "forward"),
    Binding(Action.BACK, ("s",), "back"),
    Binding(Action.LEFT, ("a",), "left"),
    Binding(Action.RIGHT, ("d",), "right"),
    Binding(Action.CW, ("e",), "rotate clockwise"),
    Binding(Action.CCW, ("q",), "rotate counter-clockwise"),
    Binding(Action.UP, ("r",), "up"),
    Binding(Action.DOWN, ("f",), "down"),
    Binding(Action.STOP, ("space",), "stop (hover)"),
    Binding(Action.TAKEOFF, ("t",), "take off"),
    Binding(Action.LAND, ("l",), "land"),
    Binding(Action.EMERGENCY, ("p",), "EMERGENCY: motors off"),
    Binding(Action.BATTERY, ("b",), "battery query"),
    Binding(Action.RRN_RECORD, ("o",), "RRN: start recording a route"),
    Binding(Action.RRN_STOP_RECORDING, ("delete",), "RRN: stop recording"),
    Binding(Action.RRN_REPEAT, ("u",), "RRN: repeat the last route"),
    Binding(Action.RRN_ABORT, ("i",), "RRN: stop/abort repeat"),
    Binding(Action.NEXT_DRONE, ("tab",), "next drone"),
    *(Binding(a, (str(n + 1),), f"drone #{n + 1}") for a, n in SELECT_DRONE.items()),
    Binding(Action.SPEED_UP, ("plus", "equals_sign"), "speed +10"),
    Binding(Action.SPEED_DOWN, ("minus",), "speed -10"),
    Binding(Action.TOGGLE_MODE, ("m",), "stick / step mode"),
    Binding(Action.HELP, ("h", "question_mark", "f1"), "help panel"),
    Binding(Action.QUIT, ("ctrl+q", "ctrl+c"), "quit (flying: land first?)"),
)


class KeymapError(ValueError):
    """A keymap override that names an unknown action or gives one key to two actions."""


@dataclass(frozen=True)
class Keymap:
    bindings: tuple[Binding, ...]

    def action_for(self, key: str) -> Action | None:
        """The action of a Textual key name; letters match in either case."""
        k = key.lower() if len(key) == 1 else key
        for b in self.bindings:
            if k in b.keys:
                return b.action
        return None

    def keys_for(self, action: Action) -> tuple[str, ...]:
        for b in self.bindings:
            if b.action is action:
                return b.keys
        return ()

    def help_rows(self) -> list[tuple[str, str]]:
        """(keys, description) for the help panel, drone selection folded into one row."""
        rows: list[tuple[str, str]] = []
        for b in self.bindings:
            if b.action in SELECT_DRONE:
                continue
            rows.append((" ".join(key_label(k) for k in b.keys), b.help))
        rows.append(("1-9", "select drone by position"))
        return rows


def key_label(key: str) -> str:
    return {"plus": "+", "minus": "-", "equals_sign": "=", "question_mark": "?", "space": "Space"}.get(
        key, key.upper() if len(key) == 1 else key.capitalize()
    )


def build_keymap(overrides: dict[str, list[str]] | None = None) -> Keymap:
    """The default table with `overrides` (action name -> keys) applied; KeymapError on conflicts."""
    overrides = overrides or {}
    names = {a.value for a in Action}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise KeymapError(f"keys: unknown action(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
    bindings = tuple(
        Binding(b.action, tuple(k if len(k) != 1 else k.lower() for k in overrides[b.action.value]), b.help)
        if b.action.value in overrides
        else b
        for b in DEFAULT_BINDINGS
    )
    seen: dict[str, Action] = {}
    for b in bindings:
        for k in b.keys:
            if k in seen:
                raise KeymapError(f"keys: {k!r} is bound to both {seen[k].value} and {b.action.value}")
            seen[k] = b.action
    return Keymap(bindings)
