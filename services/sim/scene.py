"""Pure: what a simulated Tello's camera sees from a pose, rendered with numpy straight into YUV 4:2:0.

The scene is the flying area: a checkered floor with a 1 m grid, four walls
of their own colour (so a turn shows at once which way the drone faces) with
a darker band every metre of height, and a plain ceiling; with a map, its
mission pads lie on the floor (black squares with their number in white, the
digit's top towards +x) and its obstacles stand on it as brown prisms (a
lighter top and bottom face). The camera looks
straight ahead, level (yaw only: the Tello's fixed camera also tilts with
pitch and roll, which the sim leaves out), with a pinhole model.

Every ray is (1, a, b) in the camera frame (forward, left, up): `a` depends
only on the column and `b` only on the row, so the wall a column sees and
the floor distance of a row are vectors, and only the final floor pattern is
computed per pixel. An obstacle is the same per column: where the column's
ray enters and leaves its outline (`t_in`, `t_out`, solved against every edge
at once); its sides are vertical, so in each column it covers one run of
rows for the side it enters by, with its top face just above that run (seen
from above) or its bottom face just below (seen from below), bounded by
where the ray leaves it. No depth buffer is needed: an obstacle stands on or
above the floor, so the floor never hides it; a wall hides it where the
wall is nearer in that column; and obstacles are painted far to near. The
span between the first two crossings is exact for a convex outline, which
every box is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the camera never needs shapely; only the map's converter sees its types
    from common.worldmap import WorldMap

CAMERA_HEIGHT_M = 0.05  # above the drone's reference point, so a landed drone still sees the floor

# Palette as (Y, U, V), BT.601 limited range; indices used by the renderer.
(
    FLOOR_LIGHT,
    FLOOR_DARK,
    GRID,
    CEILING,
    WALL_X_POS,
    WALL_Y_POS,
    WALL_X_NEG,
    WALL_Y_NEG,
    BAND,
    PAD,
    PAD_MARK,
    BLOCK_SIDE,
    BLOCK_TOP,
) = range(13)
PALETTE_RGB = np.array(
    [
        (170, 170, 170),  # floor, light squares
        (110, 110, 110),  # floor, dark squares
        (40, 40, 40),  # grid lines every metre
        (235, 235, 235),  # ceiling
        (200, 40, 40),  # wall ahead at power-on (+x): red
        (40, 170, 60),  # wall to the left (+y): green
        (40, 70, 200),  # wall behind (-x): blue
        (220, 200, 40),  # wall to the right (-y): yellow
        (30, 30, 30),  # metre bands on the walls
        (15, 15, 15),  # mission pad
        (250, 250, 250),  # the pad's number
        (140, 90, 50),  # obstacle sides: brown
        (200, 150, 100),  # obstacle top and bottom
    ],
    dtype=np.float32,
)
WALL_NAMES = {WALL_X_POS: "+x", WALL_Y_POS: "+y", WALL_X_NEG: "-x", WALL_Y_NEG: "-y"}


def _rgb_to_yuv(rgb: np.ndarray) -> np.ndarray:
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    y = 16 + 0.257 * r + 0.504 * g + 0.098 * b
    u = 128 - 0.148 * r - 0.291 * g + 0.439 * b
    v = 128 + 0.439 * r - 0.368 * g - 0.071 * b
    return np.stack([y, u, v], axis=1).round().clip(0, 255).astype(np.uint8)


PALETTE_YUV = _rgb_to_yuv(PALETTE_RGB)


@dataclass(frozen=True)
class Room:
    """The flying area, world frame (REP-103), centred on the drone's power-on spot unless told; metres."""

    length: float = 8.0  # along x
    width: float = 8.0  # along y
    height: float = 3.0
    x: float = 0.0  # its centre
    y: float = 0.0

    @property
    def x_max(self) -> float:
        return self.x + self.length / 2

    @property
    def x_min(self) -> float:
        return self.x - self.length / 2

    @property
    def y_max(self) -> float:
        return self.y + self.width / 2

    @property
    def y_min(self) -> float:
        return self.y - self.width / 2


def room_of(worldmap: WorldMap) -> Room:
    """The walls the camera sees with a map: the fence's bounding box, up to its ceiling."""
    x0, y0, x1, y1 = worldmap.fence.area.bounds
    return Room(x1 - x0, y1 - y0, worldmap.fence.ceiling, (x0 + x1) / 2, (y0 + y1) / 2)


@dataclass(frozen=True)
class Block:
    """An obstacle: a prism over a closed outline (x, y pairs, last = first), from `bottom` to `top`, m."""

    ring: tuple[tuple[float, float], ...]
    bottom: float
    top: float


@dataclass(frozen=True)
class FloorPad:
    """A mission pad lying on the floor: its centre (m), its number, its side (m)."""

    x: float
    y: float
    mid: int
    side: float


@dataclass(frozen=True)
class Scenery:
    """What stands in the room besides its floor and walls."""

    blocks: tuple[Block, ...] = ()
    pads: tuple[FloorPad, ...] = ()


def scenery_of(worldmap: WorldMap) -> Scenery:
    from common.worldmap import PAD_SIDE_M

    return Scenery(
        blocks=tuple(
            Block(tuple((float(x), float(y)) for x, y in ob.area.exterior.coords), ob.bottom, ob.top)
            for ob in worldmap.obstacles
        ),
        pads=tuple(FloorPad(p.x, p.y, p.mid, PAD_SIDE_M) for p in worldmap.pads),
    )


# Digits 1..8 on a 3 x 5 grid, top row first: a pad's number, readable from a few metres.
DIGITS: dict[int, tuple[str, ...]] = {
    1: (".#.", "##.", ".#.", ".#.", "###"),
    2: ("##.", "..#", ".#.", "#..", "###"),
    3: ("##.", "..#", ".#.", "..#", "##."),
    4: ("#.#", "#.#", "###", "..#", "..#"),
    5: ("###", "#..", "##.", "..#", "##."),
    6: (".##", "#..", "###", "#.#", "###"),
    7: ("###", "..#", ".#.", ".#.", ".#."),
    8: ("###", "#.#", "###", "#.#", "###"),
}
_GLYPHS = {mid: np.array([[c == "#" for c in row] for row in rows]) for mid, rows in DIGITS.items()}
GLYPH_SPAN = 0.6  # of the pad's side: the digit's square in the middle


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    z: float
    yaw: float  # deg, counter-clockwise positive


class Camera:
    """A pinhole camera of a fixed size; `render` returns one yuv420p frame as a (h*3/2, w) array."""

    def __init__(
        self, width: int, height: int, room: Room, hfov_deg: float = 70.0, scenery: Scenery = Scenery()
    ):
        if width % 2 or height % 2:
            raise ValueError("frame width and height must be even (YUV 4:2:0)")
        self.width, self.height, self.room, self.scenery = width, height, room, scenery
        self._edges = [_edges(b.ring) for b in scenery.blocks]
        self._corners = [np.asarray(b.ring[:-1], dtype=np.float64) for b in scenery.blocks]
        self._centres = [(float(c[:, 0].mean()), float(c[:, 1].mean())) for c in self._corners]
        self._rows = np.arange(height, dtype=np.float32)[:, None]
        self._half_view = math.tan(math.radians(hfov_deg) / 2)
        self.f = f = (width / 2) / self._half_view
        self.a = ((width - 1) / 2 - np.arange(width, dtype=np.float32)) / f  # left of centre > 0
        self.b = ((height - 1) / 2 - np.arange(height, dtype=np.float32)) / f  # above centre > 0

    def render(self, pose: Pose) -> np.ndarray:
        room = self.room
        c, s = math.cos(math.radians(pose.yaw)), math.sin(math.radians(pose.yaw))
        dx = (c - s * self.a).astype(np.float32)  # world direction of each column, per unit forward
        dy = (s + c * self.a).astype(np.float32)
        z = min(max(pose.z + CAMERA_HEIGHT_M, 0.01), room.height - 0.01)
        # Distance (in units of the forward component) to the wall each column sees, and which wall.
        big = np.float32(1e6)
        with np.errstate(divide="ignore"):
            tx = np.where(
                dx > 0,
                (room.x_max - pose.x) / dx,
                np.where(dx < 0, (room.x_min - pose.x) / dx, big),
            )
            ty = np.where(
                dy > 0, (room.y_max - pose.y) / dy, np.where(dy < 0, (room.y_min - pose.y) / dy, big)
            )
        tx, ty = np.maximum(tx, 0.0), np.maximum(ty, 0.0)
        x_wall = tx <= ty
        tw = np.where(x_wall, tx, ty).astype(np.float32)
        wall = np.where(
            x_wall, np.where(dx > 0, WALL_X_POS, WALL_X_NEG), np.where(dy > 0, WALL_Y_POS, WALL_Y_NEG)
        )
        along = np.where(x_wall, pose.y + tw * dy, pose.x + tw * dx)  # position along the wall, for posts

        hit_z = z + np.outer(self.b, tw)  # height where each pixel's ray meets its column's wall
        idx = np.broadcast_to(wall.astype(np.uint8), hit_z.shape).copy()
        band = (np.abs(hit_z - np.round(hit_z)) < 0.04) | (np.abs(along - np.round(along)) < 0.02)[None, :]
        idx[band] = BAND
        idx[hit_z >= room.height] = CEILING
        floor = hit_z < 0.0
        rows = np.nonzero(self.b < 0)[0]
        if rows.size:
            tf = (z / -self.b[rows])[:, None]
            fx = pose.x + tf * dx[None, :]
            fy = pose.y + tf * dy[None, :]
            checker = ((np.floor(fx * 2).astype(np.int32) + np.floor(fy * 2).astype(np.int32)) & 1).astype(
                np.uint8
            )
            pattern = np.where(checker == 1, FLOOR_DARK, FLOOR_LIGHT).astype(np.uint8)
            lines = (np.abs(fx - np.round(fx)) < 0.02) | (np.abs(fy - np.round(fy)) < 0.02)
            pattern[lines] = GRID
            for pad in self.scenery.pads:
                window = self._pad_window(pad, pose, z, c, s, int(rows[0]))
                if window is not None:
                    _draw_pad(pattern[window], fx[window], fy[window], pad)
            sub = idx[rows]
            mask = floor[rows]
            sub[mask] = pattern[mask]
            idx[rows] = sub
        seen = [k for k, corners in enumerate(self._corners) if self._in_view(corners, pose.x, pose.y, c, s)]
        seen.sort(key=lambda k: -math.hypot(self._centres[k][0] - pose.x, self._centres[k][1] - pose.y))
        for k in seen:  # far to near: a nearer obstacle paints over a farther one
            self._draw_block(idx, self.scenery.blocks[k], self._edges[k], pose.x, pose.y, z, dx, dy, tw)
        return self._yuv420(idx)

    def _in_view(self, corners: np.ndarray, px: float, py: float, c: float, s: float) -> bool:
        """False when the outline is wholly behind the camera or wholly beside its view (cheap)."""
        wx, wy = corners[:, 0] - px, corners[:, 1] - py
        forward, left = c * wx + s * wy, -s * wx + c * wy
        if forward.max() <= 0.0:
            return False
        if forward.min() <= 1e-3:
            return True  # it reaches round the camera: let the rays decide
        slope = left / forward
        return not (slope.min() > self._half_view or slope.max() < -self._half_view)

    def _draw_block(
        self,
        idx: np.ndarray,
        block: Block,
        edges: tuple[np.ndarray, np.ndarray],
        px: float,
        py: float,
        z: float,
        dx: np.ndarray,
        dy: np.ndarray,
        tw: np.ndarray,
    ) -> None:
        t_in, t_out = _span(edges, px, py, dx, dy)
        visible = np.isfinite(t_out) & (t_in < tw)  # a nearer wall hides it
        hits = np.nonzero(visible)[0]
        if not hits.size:
            return
        c0, c1 = int(hits[0]), int(hits[-1]) + 1
        mid, f = (self.height - 1) / 2, self.f
        with np.errstate(divide="ignore", invalid="ignore"):
            near = np.maximum(t_in[c0:c1], 1e-9)
            far = np.minimum(t_out[c0:c1], tw[c0:c1])
            # Rows (as real numbers) where each column's ray meets the side, top and bottom faces.
            side_a = np.where(visible[c0:c1], mid - f * (block.top - z) / near, np.nan)
            side_b = mid - f * (block.bottom - z) / near
            top_a = mid - f * (block.top - z) / far if z > block.top else side_a
            under_b = mid - f * (block.bottom - z) / far if z < block.bottom else side_b
            r0 = int(np.clip(np.floor(np.nanmin(top_a)), 0, self.height))
            r1 = int(np.clip(np.ceil(np.nanmax(under_b)) + 1, 0, self.height))
            if r0 >= r1:
                return
            rows = self._rows[r0:r1]
            side = (rows >= side_a) & (rows <= side_b)
            face = ((rows >= top_a) & (rows < side_a)) | ((rows > side_b) & (rows <= under_b))
        window = idx[r0:r1, c0:c1]
        window[face] = BLOCK_TOP
        window[side] = BLOCK_SIDE

    def _pad_window(
        self, pad: FloorPad, pose: Pose, z: float, c: float, s: float, first_row: int
    ) -> tuple[slice, slice] | None:
        """The part of the floor pattern (rows from `first_row` down) the pad can cover; None if unseen."""
        half = pad.side / 2.0
        rows: list[float] = []
        cols: list[float] = []
        for ox, oy in ((-half, -half), (-half, half), (half, -half), (half, half)):
            wx, wy = pad.x + ox - pose.x, pad.y + oy - pose.y
            forward, left = c * wx + s * wy, -s * wx + c * wy
            if forward < 1e-3:  # a corner behind the camera: take every column of the floor
                rows, cols = [float(first_row), float(self.height)], [0.0, float(self.width)]
                break
            rows.append((self.height - 1) / 2 + self.f * z / forward)
            cols.append((self.width - 1) / 2 - self.f * left / forward)
        r0 = max(first_row, math.floor(min(rows)) - 1)
        r1 = min(self.height, math.ceil(max(rows)) + 2)
        c0 = max(0, math.floor(min(cols)) - 1)
        c1 = min(self.width, math.ceil(max(cols)) + 2)
        if r0 >= r1 or c0 >= c1:
            return None
        return slice(r0 - first_row, r1 - first_row), slice(c0, c1)

    def _yuv420(self, idx: np.ndarray) -> np.ndarray:
        h, w = self.height, self.width
        out = np.empty((h * 3 // 2, w), dtype=np.uint8)
        out[:h] = PALETTE_YUV[idx, 0]
        chroma = idx[::2, ::2]
        out[h : h + h // 4] = PALETTE_YUV[chroma, 1].reshape(h // 4, w)
        out[h + h // 4 :] = PALETTE_YUV[chroma, 2].reshape(h // 4, w)
        return out


def _edges(ring: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """An outline's edges as start points and vectors, (n, 2) each."""
    pts = np.asarray(ring, dtype=np.float64)
    return pts[:-1], pts[1:] - pts[:-1]


def _span(
    edges: tuple[np.ndarray, np.ndarray], px: float, py: float, dx: np.ndarray, dy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per column, where its ray from (px, py) enters and leaves the outline (inf: it misses).

    t is in the rays' own unit (per unit forward), as the walls' and floor's distances are.
    """
    a, e = edges
    ax, ay = a[:, 0][None, :] - px, a[:, 1][None, :] - py
    ex, ey = e[:, 0][None, :], e[:, 1][None, :]
    rx, ry = dx[:, None].astype(np.float64), dy[:, None].astype(np.float64)
    denom = rx * ey - ry * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / denom
        s = (ax * ry - ay * rx) / denom
    t = np.where((np.abs(denom) > 1e-12) & (s >= 0.0) & (s < 1.0) & (t > 0.0), t, np.inf)
    t.sort(axis=1)
    crossings = np.isfinite(t).sum(axis=1)
    inside = crossings % 2 == 1  # an odd count: the camera stands over the outline
    first = t[:, 0]
    second = t[:, 1] if t.shape[1] > 1 else np.full_like(first, np.inf)
    return np.where(inside, 0.0, first), np.where(inside, first, second)


def _draw_pad(pattern: np.ndarray, fx: np.ndarray, fy: np.ndarray, pad: FloorPad) -> None:
    """Paint one pad into the floor pattern: a black square, its number in white, top towards +x."""
    half = pad.side / 2.0
    on = (np.abs(fx - pad.x) < half) & (np.abs(fy - pad.y) < half)
    if not on.any():
        return
    pattern[on] = PAD
    glyph = _GLYPHS.get(pad.mid)
    if glyph is None:
        return
    rows_n, cols_n = glyph.shape
    span = pad.side * GLYPH_SPAN
    gv = ((pad.x - fx[on]) + span / 2.0) / span  # 0 at the digit's top (+x), 1 at its bottom
    gu = ((pad.y - fy[on]) + span / 2.0) / span  # 0 at its left (+y), 1 at its right
    inside = (gv >= 0.0) & (gv < 1.0) & (gu >= 0.0) & (gu < 1.0)
    r = np.clip((gv * rows_n).astype(np.int32), 0, rows_n - 1)
    c = np.clip((gu * cols_n).astype(np.int32), 0, cols_n - 1)
    mark = inside & glyph[r, c]
    painted = pattern[on]
    painted[mark] = PAD_MARK
    pattern[on] = painted
