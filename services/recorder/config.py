"""The `[recorder]` config section."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from common.config import Section


class RecorderConfig(Section):
    dir: Path = Path("flights")  # MCAP files go here: fleet-<start time>-<n>.mcap
    max_file_mb: float = Field(64.0, gt=0.0, le=100_000.0)  # a file this big is closed and a new one begun
    max_file_s: float = Field(3600.0, gt=0.0, le=7 * 86400.0)  # so is a file this old
    keep_files: int = Field(48, ge=1, le=100_000)  # older files beyond this many are deleted
    # A chunk is finished at this size or every flush_s, whichever comes first: a killed recorder
    # loses at most the chunk being filled.
    chunk_kb: int = Field(512, ge=4, le=65_536)
    flush_s: float = Field(1.0, gt=0.0, le=60.0)
