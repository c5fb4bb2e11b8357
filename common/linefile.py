"""Reading back the line-flushed files the services write (recordings, routes).

Files are flushed line by line, so a crash leaves at most one cut-off last
line, perhaps cut inside a UTF-8 character. That line is dropped (never
parsed as a shorter number); every other line must be whole UTF-8 text.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)


class LineFileError(ValueError):
    """A file that cannot be read back; the message names the file and the line."""


@dataclass(frozen=True)
class Lines:
    lines: list[str]  # complete lines, without their newline
    cut_line: int | None  # number of the dropped cut-off last line, if there was one


def complete_lines(path: Path) -> Lines:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LineFileError(f"{path}: cannot read: {exc.strerror}") from None
    complete, newline, cut = data.rpartition(b"\n")
    raw_lines = complete.split(b"\n") if newline else []
    lines: list[str] = []
    for number, raw in enumerate(raw_lines, start=1):
        try:
            lines.append(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise LineFileError(f"{path}:{number}: not UTF-8 text") from None
    if cut:
        log.warning(
            "%s:%d: last line has no newline (cut off while being written): skipped", path, len(raw_lines) + 1
        )
    return Lines(lines, len(raw_lines) + 1 if cut else None)
