"""A top-down trajectory plot as a character grid: x (forward) points up, y (left) points left."""

from __future__ import annotations

import math

MIN_SPAN_M = 1.0
ARROWS = "↑↖←↙↓↘→↗"  # heading 0, 45, ... deg counter-clockwise, as seen from above


def render_track(
    points: list[tuple[float, float]], width: int, height: int, yaw_deg: float | None = None
) -> list[str]:
    """`height` lines of `width` characters: the path (·), the start (o) and the drone (an arrow).

    The scale is the same on both axes (a terminal cell is about twice as
    tall as wide, so a row spans twice the metres of a column) and fits
    every point with a margin; an empty track gives a blank grid.
    """
    grid = [[" "] * width for _ in range(height)]
    if not points or width < 3 or height < 3:
        return ["".join(r) for r in grid]
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    cx = (max(xs) + min(xs)) / 2
    cy = (max(ys) + min(ys)) / 2
    # metres per column such that both the x span (rows, 2 columns tall) and the y span fit
    span_y = max(max(ys) - min(ys), MIN_SPAN_M) * 1.2
    span_x = max(max(xs) - min(xs), MIN_SPAN_M) * 1.2
    per_col = max(span_y / (width - 1), span_x / (2 * (height - 1)))

    def cell(x: float, y: float) -> tuple[int, int]:
        col = round((width - 1) / 2 - (y - cy) / per_col)
        row = round((height - 1) / 2 - (x - cx) / (2 * per_col))
        return min(max(row, 0), height - 1), min(max(col, 0), width - 1)

    for x, y in points:
        r, c = cell(x, y)
        grid[r][c] = "·"
    r, c = cell(*points[0])
    grid[r][c] = "o"
    r, c = cell(*points[-1])
    grid[r][c] = (
        ARROWS[round((yaw_deg or 0.0) / 45.0) % 8] if yaw_deg is not None and math.isfinite(yaw_deg) else "@"
    )
    return ["".join(r) for r in grid]
