"""Encoding on the wire: msgpack for streams, JSON for query replies, SDK text for commands.

Encode and decode only through the models of common.models. Decoding a
command never raises: it returns the Command or a Rejection with a reason,
because every input from the network is untrusted.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import TypeVar

import msgpack
from pydantic import BaseModel, ValidationError

from common.models import Command

MSGPACK = "application/msgpack"
JSON = "application/json"
TEXT = "text/plain"

MAX_COMMAND_BYTES = 1024

M = TypeVar("M", bound=BaseModel)


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected model."""


def control_text(payload: bytes, max_bytes: int) -> str:
    """A control key's payload as stripped text (a word or a JSON object), or DecodeError saying why not."""
    if len(payload) > max_bytes:
        raise DecodeError(f"control payload too large ({len(payload)} bytes)")
    try:
        return payload.decode("utf-8").strip()
    except UnicodeDecodeError:
        raise DecodeError("control payload is not UTF-8 text or JSON") from None


def control_object(text: str, fields: Collection[str]) -> dict[str, object]:
    """A JSON control (text from control_text) as its object, or DecodeError: not JSON, not an
    object, or a field not among `fields` (a typo must not pass for a default)."""
    try:
        obj = json.loads(text)
    except ValueError:
        raise DecodeError("malformed JSON") from None
    if not isinstance(obj, dict):
        raise DecodeError("JSON control must be an object")
    unknown = set(obj) - set(fields)
    if unknown:
        raise DecodeError(f"unknown field(s): {', '.join(sorted(unknown))}")
    return obj


def to_msgpack(msg: BaseModel) -> bytes:
    """The msgpack of `msg.model_dump(mode="json")`, byte for byte, without building that dict.

    A model's `__dict__` holds its fields in declaration order, already validated: msgpack
    packs it as it stands (str enums as their value, tuples as arrays), nested models and other
    enums through `_plain`. This is the streams' hot path (every state frame, pose and truth);
    bytes fields, which JSON mode would turn into text, are for to_msgpack_binary.
    """
    return msgpack.packb(msg.__dict__, default=_plain, use_bin_type=True)


def _plain(obj: object) -> object:
    if isinstance(obj, BaseModel):
        return obj.__dict__
    if isinstance(obj, Enum):
        return obj.value
    raise TypeError(f"cannot encode {type(obj).__name__} as msgpack")


def to_msgpack_binary(msg: BaseModel) -> bytes:
    """msgpack with bytes fields as msgpack binary (video frames); `decode` reads it back."""
    return msgpack.packb(msg.model_dump(), use_bin_type=True)


def to_json(msg: BaseModel) -> bytes:
    return msg.model_dump_json().encode()


def encode(msg: BaseModel, fmt: str = JSON) -> tuple[bytes, str]:
    """Encode for a query reply in the asked format (`json` default, or `msgpack`)."""
    if fmt in ("msgpack", MSGPACK):
        return to_msgpack(msg), MSGPACK
    return to_json(msg), JSON


def encode_list(items: Sequence[BaseModel], fmt: str = JSON) -> tuple[bytes, str]:
    data = [m.model_dump(mode="json") for m in items]
    if fmt in ("msgpack", MSGPACK):
        return msgpack.packb(data, use_bin_type=True), MSGPACK
    return json.dumps(data).encode(), JSON


def decode_obj(payload: bytes) -> object:
    """Decode msgpack or JSON bytes into plain Python data (JSON tried first for `{`/`[`)."""
    if payload[:1] in (b"{", b"[", b'"'):
        try:
            return json.loads(payload)
        except (ValueError, UnicodeDecodeError):
            pass
    try:
        return msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types for garbage
        raise DecodeError(f"neither JSON nor msgpack: {exc.__class__.__name__}") from None


def decode(payload: bytes, model: type[M]) -> M:
    """Decode a msgpack or JSON payload into `model`; DecodeError on anything else."""
    return validated(decode_obj(payload), model)


def decode_or_none(payload: bytes, model: type[M]) -> M | None:
    """As decode, None for a payload that is not a `model`: what a subscriber that drops garbage wants."""
    try:
        return decode(payload, model)
    except DecodeError:
        return None


def validated(obj: object, model: type[M]) -> M:
    """Plain data (from decode_obj) as `model`; DecodeError if it is not one."""
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        raise DecodeError(validation_reason(exc)) from None


def validation_reason(exc: ValidationError) -> str:
    """One line naming each bad field and what is wrong with it."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "payload"
        msg = err["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}")
    return "; ".join(parts)


@dataclass(frozen=True)
class Rejection:
    reason: str
    token: str | int | None = None
    source: str | None = None


def decode_command(payload: bytes) -> Command | Rejection:
    """A command from any of the three accepted forms: msgpack map, JSON object, SDK text."""
    if len(payload) > MAX_COMMAND_BYTES:
        return Rejection(f"payload too large ({len(payload)} bytes > {MAX_COMMAND_BYTES})")
    if not payload:
        return Rejection("empty payload")
    obj: object
    if payload[:1] in (b"{", b"["):
        try:
            obj = json.loads(payload)
        except (ValueError, UnicodeDecodeError):
            return Rejection("malformed JSON")
    elif payload[0] < 0x80 and _looks_like_text(payload):  # a msgpack map's first byte is >= 0x80
        try:
            return Command.from_text(payload.decode("ascii"))
        except ValidationError as exc:
            return Rejection(validation_reason(exc))
        except ValueError as exc:
            return Rejection(str(exc))
    else:
        try:
            obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
        except Exception:
            return Rejection("undecodable payload: not SDK text, JSON or msgpack")
    if not isinstance(obj, dict):
        return Rejection(f"command must be a map, got {type(obj).__name__}")
    raw_token = obj.get("token")
    token = raw_token if isinstance(raw_token, (str, int)) and not isinstance(raw_token, bool) else None
    source = obj.get("source") if isinstance(obj.get("source"), str) else None
    try:
        return Command.model_validate(obj)
    except ValidationError as exc:
        return Rejection(validation_reason(exc), token=token, source=source)


def _looks_like_text(payload: bytes) -> bool:
    try:
        text = payload.decode("ascii")
    except UnicodeDecodeError:
        return False
    return text.strip() != "" and all(c.isprintable() or c in "\r\n\t" for c in text)


def command_payload(command: Command) -> bytes:
    """The msgpack form of a command, as teleop and rrn send it."""
    return to_msgpack(command)
