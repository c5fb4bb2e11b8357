"""The sim camera draws the map's pads and obstacles where the geometry puts them (checked on the
rendered frame, before any encoding)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from common.worldmap import load_map
from services.sim.camera import CameraParams, DroneCamera
from services.sim.scene import (
    BAND,
    BLOCK_SIDE,
    BLOCK_TOP,
    CAMERA_HEIGHT_M,
    DIGITS,
    GLYPH_SPAN,
    PAD,
    PAD_MARK,
    PALETTE_YUV,
    WALL_X_POS,
    Block,
    Camera,
    FloorPad,
    Pose,
    Room,
    Scenery,
    room_of,
    scenery_of,
)

W, H, HFOV = 640, 480, 70.0
F = (W / 2) / math.tan(math.radians(HFOV) / 2)
BOX = Block(((2.0, -0.3), (2.6, -0.3), (2.6, 0.3), (2.0, 0.3), (2.0, -0.3)), 0.0, 0.5)


def luma(kind: int) -> int:
    return int(PALETTE_YUV[kind, 0])


def pixel(cam: Pose, x: float, y: float, z: float) -> tuple[int, int]:
    """Where a world point lands in the frame (row, column): a pinhole looking along the drone's yaw."""
    yaw = math.radians(cam.yaw)
    dx, dy, dz = x - cam.x, y - cam.y, z - (cam.z + CAMERA_HEIGHT_M)
    forward = math.cos(yaw) * dx + math.sin(yaw) * dy
    left = -math.sin(yaw) * dx + math.cos(yaw) * dy
    return round((H - 1) / 2 - F * dz / forward), round((W - 1) / 2 - F * left / forward)


def frame(scenery: Scenery, pose: Pose) -> np.ndarray:
    return Camera(W, H, Room(), HFOV, scenery).render(pose)[:H]  # the Y plane


@pytest.mark.parametrize("mid", [1, 3, 8])
def test_a_pad_lies_where_it_is_with_its_number_in_it(mid: int):
    pad = FloorPad(1.0, 0.0, mid, 0.2)  # on the grid line at x = 1 m: the pad covers it
    cam = Pose(0.3, 0.0, 0.25, 0.0)
    y = frame(Scenery(pads=(pad,)), cam)
    span = pad.side * GLYPH_SPAN
    for r, row in enumerate(DIGITS[mid]):
        for c, cell in enumerate(row):
            at = pixel(
                cam, pad.x + span / 2 - (r + 0.5) * span / 5, pad.y + span / 2 - (c + 0.5) * span / 3, 0.0
            )
            assert y[at] == luma(PAD_MARK if cell == "#" else PAD), (r, c)
    border = pixel(cam, pad.x + 0.09, pad.y + 0.09, 0.0)  # inside the square, outside the digit
    assert y[border] == luma(PAD)
    beside = pixel(cam, pad.x, pad.y + 0.2, 0.0)
    assert y[beside] not in (luma(PAD), luma(PAD_MARK))
    assert luma(PAD) not in Camera(W, H, Room(), HFOV).render(cam)[:H]  # no map, no pad


def test_a_box_stands_where_it_is_and_hides_what_is_behind_it():
    behind = FloorPad(3.2, 0.0, 4, 0.3)
    cam = Pose(0.0, 0.0, 0.3, 0.0)
    y = frame(Scenery(blocks=(BOX,), pads=(behind,)), cam)
    top_left, bottom_right = pixel(cam, 2.0, 0.28, 0.48), pixel(cam, 2.0, -0.28, 0.02)
    face = y[top_left[0] : bottom_right[0] + 1, top_left[1] : bottom_right[1] + 1]
    assert face.size > 1000 and (face == luma(BLOCK_SIDE)).all()
    for outside in (pixel(cam, 2.0, 0.36, 0.25), pixel(cam, 2.0, -0.36, 0.25), pixel(cam, 2.0, 0.0, 0.56)):
        assert y[outside] != luma(BLOCK_SIDE), outside
    # The pad behind the box is hidden where the box is in front of it, and seen beside it.
    assert y[pixel(cam, 3.2, 0.0, 0.0)] == luma(BLOCK_SIDE)
    wide = Scenery(blocks=(BOX,), pads=(FloorPad(3.2, 0.6, 4, 0.3),))
    assert frame(wide, cam)[pixel(cam, 3.2, 0.6, 0.0)] in (luma(PAD), luma(PAD_MARK))


def test_from_above_a_box_shows_its_top():
    cam = Pose(0.2, 0.0, 1.2, 0.0)
    y = frame(Scenery(blocks=(BOX,)), cam)
    assert y[pixel(cam, 2.3, 0.0, 0.5)] == luma(BLOCK_TOP)
    assert y[pixel(cam, 2.0, 0.0, 0.45)] == luma(BLOCK_SIDE)
    turned = Pose(0.2, 0.0, 1.2, 180.0)  # facing away: the box is not in the frame
    assert luma(BLOCK_SIDE) not in frame(Scenery(blocks=(BOX,)), turned)


def test_a_polygon_obstacle_is_drawn_by_its_outline():
    wedge = Block(((2.0, -0.5), (2.0, 0.5), (2.8, 0.0), (2.0, -0.5)), 0.0, 1.0)  # a point towards +x
    cam = Pose(4.0, 0.0, 0.4, 180.0)  # looking back at its point
    y = frame(Scenery(blocks=(wedge,)), cam)
    assert y[pixel(cam, 2.8, 0.0, 0.5)] == luma(BLOCK_SIDE)
    assert y[pixel(cam, 2.8, 0.35, 0.5)] != luma(BLOCK_SIDE)  # beside the point: behind it is the wall
    assert y[pixel(cam, 2.0, 0.45, 0.5)] == luma(BLOCK_SIDE)  # the wide end shows past the point's sides


def test_the_map_gives_the_camera_its_pads_and_obstacles():
    room = load_map(Path(__file__).resolve().parents[2] / "deploy" / "room.geojson")
    scenery = scenery_of(room)
    assert [(p.x, p.y, p.mid) for p in scenery.pads] == [(1.0, 0.0, 1)]
    assert [(b.bottom, b.top) for b in scenery.blocks] == [(0.0, 2.5), (0.0, 0.75)]
    assert {pt for b in scenery.blocks[:1] for pt in b.ring} == {
        (2.2, -0.3),
        (2.8, -0.3),
        (2.8, 0.3),
        (2.2, 0.3),
    }


def test_with_a_map_the_walls_are_the_fences():
    room = room_of(load_map(Path(__file__).resolve().parents[2] / "deploy" / "room.geojson"))
    assert (room.x_min, room.x_max, room.y_min, room.y_max, room.height) == (-1.0, 5.0, -3.0, 3.0, 2.5)
    cam = Pose(0.0, 2.3, 1.0, 0.0)  # looking +x along the side of the room with nothing in the way
    y = Camera(W, H, room, HFOV).render(cam)[:H]
    assert y[pixel(cam, 5.0, 2.3, 1.3)] == luma(WALL_X_POS)  # the fence's side at x = 5 m
    assert y[pixel(cam, 4.5, 2.3, 0.0)] not in (luma(WALL_X_POS), luma(BAND))  # floor in front of it
    assert Camera(W, H, Room(), HFOV).render(cam)[:H][pixel(cam, 4.5, 2.3, 0.0)] in (
        luma(WALL_X_POS),
        luma(BAND),
    )  # the default room's wall stands at x = 4 m


def test_a_still_drone_is_rendered_once_and_a_moving_one_every_frame():
    cam = DroneCamera(
        "1", CameraParams(width=W, height=H), Camera(W, H, Room(), HFOV, Scenery(blocks=(BOX,)))
    )
    here = Pose(0.0, 0.0, 0.3, 0.0)
    first = cam.picture(here)
    assert cam.picture(Pose(0.0, 0.0, 0.3, 0.0)) is first  # the same pose: the same frame, not rendered again
    turned = cam.picture(Pose(0.0, 0.0, 0.3, 5.0))
    assert turned is not first and not np.array_equal(turned, first)
    assert np.array_equal(
        turned, Camera(W, H, Room(), HFOV, Scenery(blocks=(BOX,))).render(Pose(0.0, 0.0, 0.3, 5.0))
    )
