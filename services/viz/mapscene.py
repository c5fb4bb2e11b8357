"""Pure: the map of the flying area (common.worldmap) as Foxglove scene entities in the world frame.

- the fence: its outline at the floor and at the ceiling as line strips, and its vertical edges;
- each obstacle: a cube when it is an axis-aligned box (a Point obstacle, or a rectangle), else its
  prism as triangles (the polygon's constrained Delaunay triangles for the top and bottom, two
  triangles per side), with its outline and id;
- each mission pad: a flat square on the floor with its number.

Entity ids are `map/fence`, `map/obstacle/<id>` and `map/pad/<id>`, so a new map replaces the old.
"""

from __future__ import annotations

import shapely
from foxglove.messages import (
    Color,
    CubePrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)
from foxglove.messages import Pose as FxPose
from shapely.geometry import Polygon

from common.worldmap import PAD_SIDE_M, Obstacle, Pad, WorldMap

WORLD = "world"
_FENCE = Color(r=1.0, g=0.2, b=0.2, a=1.0)
_OBSTACLE = Color(r=0.55, g=0.45, b=0.35, a=0.85)
_OUTLINE = Color(r=0.2, g=0.15, b=0.1, a=1.0)
_PAD = Color(r=0.1, g=0.1, b=0.1, a=1.0)
_LABEL = Color(r=1.0, g=1.0, b=1.0, a=1.0)
_PAD_THICKNESS = 0.005  # m: flat, just above the floor grid


def map_scene(worldmap: WorldMap, t: float) -> SceneUpdate:
    stamp = Timestamp.from_epoch_secs(t)
    return SceneUpdate(
        entities=[
            _fence(worldmap, stamp),
            *(_obstacle(ob, stamp) for ob in worldmap.obstacles),
            *(_pad(pad, stamp) for pad in worldmap.pads),
        ]
    )


def _pose(x: float, y: float, z: float) -> FxPose:
    return FxPose(position=Vector3(x=x, y=y, z=z))


def _ring(poly: Polygon, z: float) -> list[Point3]:
    return [Point3(x=x, y=y, z=z) for x, y in poly.exterior.coords]


def _fence(worldmap: WorldMap, stamp: Timestamp) -> SceneEntity:
    f = worldmap.fence
    corners = f.area.exterior.coords[:-1]
    edges = [p for x, y in corners for p in (Point3(x=x, y=y, z=f.floor), Point3(x=x, y=y, z=f.ceiling))]
    lines = [
        _fence_line(LinePrimitiveLineType.LineStrip, _ring(f.area, f.floor)),
        _fence_line(LinePrimitiveLineType.LineStrip, _ring(f.area, f.ceiling)),
        _fence_line(LinePrimitiveLineType.LineList, edges),
    ]
    return SceneEntity(timestamp=stamp, frame_id=WORLD, id="map/fence", lines=lines)


def _fence_line(kind: LinePrimitiveLineType, points: list[Point3]) -> LinePrimitive:
    return LinePrimitive(type=kind, thickness=3.0, scale_invariant=True, points=points, color=_FENCE)


def is_box(area: Polygon) -> bool:
    """An axis-aligned rectangle: drawn as one cube."""
    return len(area.exterior.coords) == 5 and abs(area.envelope.area - area.area) < 1e-9


def _obstacle(ob: Obstacle, stamp: Timestamp) -> SceneEntity:
    height = ob.top - ob.bottom
    mid = ob.bottom + height / 2.0
    cx, cy = ob.area.centroid.x, ob.area.centroid.y
    label = TextPrimitive(
        pose=_pose(cx, cy, ob.top + 0.1),
        billboard=True,
        font_size=12.0,
        scale_invariant=True,
        color=_OUTLINE,
        text=ob.id,
    )
    outline = [
        LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            thickness=1.5,
            scale_invariant=True,
            points=_ring(ob.area, z),
            color=_OUTLINE,
        )
        for z in (ob.bottom, ob.top)
    ]
    cubes: list[CubePrimitive] = []
    triangles: list[TriangleListPrimitive] = []
    if is_box(ob.area):
        x0, y0, x1, y1 = ob.area.bounds
        cubes.append(
            CubePrimitive(
                pose=_pose((x0 + x1) / 2.0, (y0 + y1) / 2.0, mid),
                size=Vector3(x=x1 - x0, y=y1 - y0, z=height),
                color=_OBSTACLE,
            )
        )
    else:
        triangles.append(TriangleListPrimitive(points=prism_triangles(ob), color=_OBSTACLE))
    return SceneEntity(
        timestamp=stamp,
        frame_id=WORLD,
        id=f"map/obstacle/{ob.id}",
        cubes=cubes,
        triangles=triangles,
        lines=outline,
        texts=[label],
    )


def prism_triangles(ob: Obstacle) -> list[Point3]:
    """The obstacle's solid as a triangle list: its top and bottom faces, then two triangles a side."""
    out: list[Point3] = []
    for tri in shapely.constrained_delaunay_triangles(ob.area).geoms:
        corners = tri.exterior.coords[:3]
        for z in (ob.bottom, ob.top):
            out += [Point3(x=x, y=y, z=z) for x, y in corners]
    ring = ob.area.exterior.coords
    for (ax, ay), (bx, by) in zip(ring, ring[1:]):
        a0, b0 = Point3(x=ax, y=ay, z=ob.bottom), Point3(x=bx, y=by, z=ob.bottom)
        a1, b1 = Point3(x=ax, y=ay, z=ob.top), Point3(x=bx, y=by, z=ob.top)
        out += [a0, b0, b1, a0, b1, a1]
    return out


def _pad(pad: Pad, stamp: Timestamp) -> SceneEntity:
    return SceneEntity(
        timestamp=stamp,
        frame_id=WORLD,
        id=f"map/pad/{pad.id}",
        cubes=[
            CubePrimitive(
                pose=_pose(pad.x, pad.y, _PAD_THICKNESS / 2.0),
                size=Vector3(x=PAD_SIDE_M, y=PAD_SIDE_M, z=_PAD_THICKNESS),
                color=_PAD,
            )
        ],
        texts=[
            TextPrimitive(
                pose=_pose(pad.x, pad.y, 0.05),
                billboard=True,
                font_size=16.0,
                scale_invariant=True,
                color=_LABEL,
                text=f"m{pad.mid}",
            )
        ],
    )
