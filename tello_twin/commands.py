"""Every SDK command of common.sdk.COMMANDS as a method: names, parameters, reply types.

The methods of Drone and AsyncDrone are generated from the SDK table, so a
command added to the table is a method at once. Naming rules:
- a read (`battery?`) is named after its word: `battery()`;
- a command whose name a read already takes is prefixed: `speed 50` is
  `set_speed(50)`, `wifi ssid pass` is `set_wifi(ssid, pass_)`;
- a parameter named like a Python keyword gets a trailing underscore.
"""

from __future__ import annotations

import inspect
import keyword
from collections.abc import Callable
from dataclasses import dataclass

from common import sdk


def _seconds(reply: str) -> int:
    """`time?` answers whole seconds with a unit: `12s`."""
    return int(reply.strip().removesuffix("s"))


# How each read's answer is typed; a read missing here returns its text.
READ_TYPES: dict[str, Callable[[str], int | float | str]] = {
    "battery?": int,
    "speed?": float,
    "time?": _seconds,
    "wifi?": int,
    "sdk?": str,
    "sn?": str,
}


@dataclass(frozen=True)
class Method:
    name: str  # the Python name
    spec: sdk.CommandSpec
    params: tuple[str, ...]
    optional: tuple[str, ...] = ()  # given all together or not at all (`go`'s pad: mid)

    def signature(self) -> inspect.Signature:
        kind = inspect.Parameter.POSITIONAL_OR_KEYWORD
        return inspect.Signature(
            [inspect.Parameter("self", kind)]
            + [inspect.Parameter(p, kind) for p in self.params]
            + [inspect.Parameter(p, kind, default=None) for p in self.optional]
        )

    def arguments(
        self, obj: object, args: tuple[int | str, ...], kwargs: dict[str, int | str]
    ) -> tuple[int | str, ...]:
        """The command's arguments from a call of the method, in the SDK's order; TypeError as Python's own.

        A call that passes every argument by position (`d.forward(50)`, the
        usual one) needs no binding; any other goes through the signature,
        which raises the messages of a Python function.
        """
        if not kwargs and len(args) in (len(self.params), len(self.params) + len(self.optional)):
            return args
        bound = self.signature().bind(obj, *args, **kwargs)
        given = tuple(bound.arguments[p] for p in self.params)
        extra = [bound.arguments.get(p) for p in self.optional]
        if all(v is None for v in extra):
            return given
        if any(v is None for v in extra):
            raise TypeError(f"{self.name}() takes {', '.join(self.optional)} all together or not at all")
        return given + tuple(v for v in extra if v is not None)

    def doc(self) -> str:
        if self.spec.reply is sdk.Reply.VALUE:
            typ = READ_TYPES.get(self.spec.name, str)
            returns = f"the drone's answer as {getattr(typ, '__name__', 'str')}"
        elif self.spec.reply is sdk.Reply.NONE:
            returns = "None once the driver has sent it (the drone never answers it)"
        else:
            returns = "None once the drone has answered ok"
        words = [a.name for a in self.spec.args] + [f"[{a.name}]" for a in self.spec.optional]
        args = f" {' '.join(words)}" if words else ""
        return (
            f"`{self.spec.name}{args}`: {self.spec.doc}.\n\nReturns {returns}; "
            "raises a tello_twin.TelloTwinError subclass with the driver's reason otherwise."
        )


def _param(name: str) -> str:
    return f"{name}_" if keyword.iskeyword(name) else name


def methods() -> list[Method]:
    reads = {s.name.removesuffix("?") for s in sdk.COMMANDS.values() if s.reply is sdk.Reply.VALUE}
    out = []
    for spec in sdk.COMMANDS.values():
        if spec.reply is sdk.Reply.VALUE:
            name = spec.name.removesuffix("?")
        else:
            name = f"set_{spec.name}" if spec.name in reads else spec.name
        out.append(
            Method(
                name,
                spec,
                tuple(_param(a.name) for a in spec.args),
                tuple(_param(a.name) for a in spec.optional),
            )
        )
    return out


def parse_reply(spec: sdk.CommandSpec, reply: str | None) -> int | float | str | None:
    """The typed value of an answer; ValueError if a read's answer is not of its type."""
    if spec.reply is not sdk.Reply.VALUE:
        return None
    return READ_TYPES.get(spec.name, str)((reply or "").strip())


def install(cls: type, make: Callable[[Method], Callable[..., object]]) -> None:
    """Add one method per SDK command to `cls`, built by `make` (sync or async)."""
    for m in methods():
        fn = make(m)
        fn.__name__ = fn.__qualname__ = m.name
        fn.__doc__ = m.doc()
        fn.__signature__ = m.signature()  # type: ignore[attr-defined]
        setattr(cls, m.name, fn)
