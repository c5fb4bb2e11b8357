"""Pure: what a simulated Tello's camera sees from a pose, rendered with numpy straight into YUV 4:2:0.

The scene is the flying area: a checkered floor with a 1 m grid, four walls
of their own colour (so a turn shows at once which way the drone faces) with
a darker band every metre of height, and a plain ceiling. The camera looks
straight ahead, level (yaw only: the Tello's fixed camera also tilts with
pitch and roll, which the sim leaves out), with a pinhole model.

Every ray is (1, a, b) in the camera frame (forward, left, up): `a` depends
only on the column and `b` only on the row, so the wall a column sees and
the floor distance of a row are vectors, and only the final floor pattern is
computed per pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CAMERA_HEIGHT_M = 0.05  # above the drone's reference point, so a landed drone still sees the floor

# Palette as (Y, U, V), BT.601 limited range; indices used by the renderer.
FLOOR_LIGHT, FLOOR_DARK, GRID, CEILING, WALL_X_POS, WALL_Y_POS, WALL_X_NEG, WALL_Y_NEG, BAND = range(9)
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
    """The flying area, world frame (REP-103), centred on the drone's power-on spot; metres."""

    length: float = 8.0  # along x
    width: float = 8.0  # along y
    height: float = 3.0


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    z: float
    yaw: float  # deg, counter-clockwise positive


class Camera:
    """A pinhole camera of a fixed size; `render` returns one yuv420p frame as a (h*3/2, w) array."""

    def __init__(self, width: int, height: int, room: Room, hfov_deg: float = 70.0):
        if width % 2 or height % 2:
            raise ValueError("frame width and height must be even (YUV 4:2:0)")
        self.width, self.height, self.room = width, height, room
        f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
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
                (room.length / 2 - pose.x) / dx,
                np.where(dx < 0, (-room.length / 2 - pose.x) / dx, big),
            )
            ty = np.where(
                dy > 0, (room.width / 2 - pose.y) / dy, np.where(dy < 0, (-room.width / 2 - pose.y) / dy, big)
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
            sub = idx[rows]
            mask = floor[rows]
            sub[mask] = pattern[mask]
            idx[rows] = sub
        return self._yuv420(idx)

    def _yuv420(self, idx: np.ndarray) -> np.ndarray:
        h, w = self.height, self.width
        out = np.empty((h * 3 // 2, w), dtype=np.uint8)
        out[:h] = PALETTE_YUV[idx, 0]
        chroma = idx[::2, ::2]
        out[h : h + h // 4] = PALETTE_YUV[chroma, 1].reshape(h // 4, w)
        out[h + h // 4 :] = PALETTE_YUV[chroma, 2].reshape(h // 4, w)
        return out
