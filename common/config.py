"""Config files: TOML or JSON, validated by a pydantic model, with errors that name the field.

One file can configure the whole stack: each service reads its own section
(`[driver]`, `[twin]`, ...); a missing file section means all defaults.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A config that cannot be used; the message names the file and the field."""


class Section(BaseModel):
    """Base of every service's config section: unknown keys are errors (typos must not pass)."""

    model_config = ConfigDict(extra="forbid")


def read_file(path: str | Path) -> dict[str, object]:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"config {p}: cannot read: {exc.strerror}") from None
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(
            f"config {p}: not valid {'JSON' if p.suffix == '.json' else 'TOML'}: {exc}"
        ) from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {p}: top level must be a table")
    return data


def load_section(
    model: type[M], path: str | Path | None, section: str, overrides: dict[str, object] | None = None
) -> M:
    """Validate `[section]` of the file at `path` (all defaults without a file), then `overrides` on top."""
    data: dict[str, object] = {}
    where = "defaults"
    if path is not None:
        whole = read_file(path)
        raw = whole.get(section, {})
        if not isinstance(raw, dict):
            raise ConfigError(f"config {path}: [{section}] must be a table")
        data = dict(raw)
        where = f"config {path} [{section}]"
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errs = []
        for err in exc.errors():
            field = ".".join(str(p) for p in err["loc"]) or section
            errs.append(f"{field}: {err['msg']} (got {err.get('input')!r})")
        raise ConfigError(f"{where}: " + "; ".join(errs)) from None
