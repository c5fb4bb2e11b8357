"""The `--map` option every service shares: no map, or a validated one; a bad file is a one-line error.

Kept apart from common.worldmap so that a process started without a map
never imports shapely.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from common.config import ConfigError

if TYPE_CHECKING:
    from common.worldmap import WorldMap


def load_optional_map(path: str | None) -> WorldMap | None:
    if path is None:
        return None
    from common.worldmap import MapError, load_map

    try:
        return load_map(path)
    except MapError as exc:
        raise ConfigError(f"{exc} (fix the map or leave out --map)") from None
