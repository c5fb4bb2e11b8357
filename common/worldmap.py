"""The map of the flying area: one GeoJSON file read by the sim, the twin and the driver's guard.

Coordinates are metres in the project's world frame (REP-103: x forward at
power-on, y left, z up), not longitude/latitude; docs/map.md is the format.
Features are told apart by `properties.kind`:

- `fence` (exactly one, a Polygon): the flying area, from `floor` to `ceiling`
  (m); `walls: true` makes its sides and ceiling solid for the sim (a room).
- `obstacle` (a Polygon, or a Point with `size: [dx, dy]` for an axis-aligned
  box centred there): solid from `bottom` to `top` (m).
- `pad` (a Point): a mission pad, `mid` 1..8.
- `start` (a Point): where drone `drone` stands at power-on.

`load_map` validates the whole file once and raises MapError naming the
feature (index and id) and the field; the geometry is shapely's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import shapely
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from shapely.geometry import LineString, Point, Polygon, box
from shapely.validation import explain_validity

Vec3 = tuple[float, float, float]


class MapError(ValueError):
    """A map that cannot be used; the message names the file, the feature and the field."""


# ---- the file, as pydantic sees it ---------------------------------------------


class _Strict(BaseModel):
    # JSON's NaN and Infinity are no place: a NaN top made the sim's pillar endless and the guard's absent.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _PointGeometry(_Strict):
    type: Literal["Point"]
    coordinates: tuple[float, float]


class _PolygonGeometry(_Strict):
    type: Literal["Polygon"]
    coordinates: list[list[tuple[float, float]]] = Field(min_length=1)


class _FenceProps(_Strict):
    kind: Literal["fence"]
    floor: float = 0.0
    ceiling: float = Field(gt=0.0)
    walls: bool = False
    name: str | None = None

    @model_validator(mode="after")
    def _ceiling_above_floor(self) -> _FenceProps:
        if self.ceiling <= self.floor:
            raise ValueError(f"ceiling {self.ceiling} must be above floor {self.floor}")
        return self


class _ObstacleProps(_Strict):
    kind: Literal["obstacle"]
    bottom: float = 0.0
    top: float
    size: tuple[float, float] | None = None  # with a Point geometry: a box dx by dy, m
    name: str | None = None

    @model_validator(mode="after")
    def _top_above_bottom(self) -> _ObstacleProps:
        if self.top <= self.bottom:
            raise ValueError(f"top {self.top} must be above bottom {self.bottom}")
        if self.size is not None and min(self.size) <= 0.0:
            raise ValueError(f"size {list(self.size)} must be positive")
        return self


class _PadProps(_Strict):
    kind: Literal["pad"]
    mid: int = Field(ge=1, le=8)


class _StartProps(_Strict):
    kind: Literal["start"]
    drone: str = Field(min_length=1, max_length=64)


_Props = Annotated[_FenceProps | _ObstacleProps | _PadProps | _StartProps, Field(discriminator="kind")]


class _Feature(_Strict):
    type: Literal["Feature"]
    id: str | int | None = None
    properties: _Props
    geometry: Annotated[_PointGeometry | _PolygonGeometry, Field(discriminator="type")]


class _Collection(_Strict):
    type: Literal["FeatureCollection"]
    name: str | None = None
    features: list[dict[str, object]]


# ---- the map, as the services use it --------------------------------------------


@dataclass(frozen=True)
class Fence:
    area: Polygon
    floor: float
    ceiling: float
    walls: bool


@dataclass(frozen=True)
class Obstacle:
    id: str
    area: Polygon
    bottom: float
    top: float


PAD_SIDE_M = 0.2  # a mission pad's printed square, about the size of the Tello EDU's card


@dataclass(frozen=True)
class Pad:
    id: str
    mid: int
    x: float
    y: float


@dataclass(frozen=True)
class Whereabouts:
    """A point with respect to the map: how far from the fence's edge and the nearest obstacle."""

    fence: float  # m to the nearest side, floor or ceiling; negative outside the fence
    obstacle: float | None  # m to the nearest obstacle (0 inside one), None without obstacles
    obstacle_id: str | None


@dataclass(frozen=True)
class WorldMap:
    name: str
    fence: Fence
    obstacles: tuple[Obstacle, ...]
    pads: tuple[Pad, ...]
    starts: dict[str, tuple[float, float]]

    def start(self, drone_id: str) -> tuple[float, float] | None:
        return self.starts.get(drone_id)

    def fence_margin(self, p: Sequence[float], floor: bool = True) -> float:
        """Signed distance to the fence's boundary (sides, floor, ceiling): positive inside.

        `floor=False` leaves the floor out: a drone taking off from it, or one
        whose dead-reckoned height has drifted a few mm below it, is not out.
        """
        x, y, z = p[0], p[1], p[2]
        f = self.fence
        pt = Point(x, y)
        side = f.area.exterior.distance(pt)
        horizontal = side if f.area.contains(pt) else -side
        return min(horizontal, f.ceiling - z, *((z - f.floor,) if floor else ()))

    def obstacle_distance(self, p: Sequence[float]) -> tuple[float, Obstacle] | None:
        """Distance (m, 0 inside) to the nearest obstacle and that obstacle; None without obstacles."""
        best: tuple[float, Obstacle] | None = None
        pt = Point(p[0], p[1])
        for ob in self.obstacles:
            dh = ob.area.distance(pt)
            dv = max(ob.bottom - p[2], p[2] - ob.top, 0.0)
            d = math.hypot(dh, dv)
            if best is None or d < best[0]:
                best = (d, ob)
        return best

    def whereabouts(self, p: Sequence[float]) -> Whereabouts:
        near = self.obstacle_distance(p)
        return Whereabouts(
            fence=self.fence_margin(p),
            obstacle=None if near is None else near[0],
            obstacle_id=None if near is None else near[1].id,
        )

    def hit(self, p: Sequence[float], radius: float) -> str | None:
        """What a body of `radius` at `p` touches: `obstacle <id>`, `wall` or `ceiling`; None if clear."""
        near = self.obstacle_distance(p)
        if near is not None and near[0] < radius:
            return f"obstacle {near[1].id}"
        if self.fence.walls:
            pt = Point(p[0], p[1])
            if not self.fence.area.contains(pt) or self.fence.area.exterior.distance(pt) < radius:
                return "wall"
            if p[2] + radius > self.fence.ceiling:
                return "ceiling"
        return None

    def path_conflict(self, points: Sequence[Vec3], margin: float) -> str | None:
        """Why the polyline through `points` is unsafe (leaves the fence, or passes within `margin`
        of an obstacle), or None when it is clear."""
        f = self.fence
        inner = f.area.buffer(-margin)
        for k, (a, b) in enumerate(zip(points, points[1:])):
            seg = LineString([a[:2], b[:2]]) if a[:2] != b[:2] else Point(a[:2])
            if not inner.covers(seg):
                return f"leaves the fence (within {margin:g} m of its side) on leg {k + 1}"
            low, high = min(a[2], b[2]), max(a[2], b[2])
            if high > f.ceiling - margin:
                return f"above the fence's ceiling ({f.ceiling:g} m, margin {margin:g} m) on leg {k + 1}"
            if low < f.floor:
                return f"below the fence's floor ({f.floor:g} m) on leg {k + 1}"
            for ob in self.obstacles:
                part = _within_heights(a, b, ob.bottom - margin, ob.top + margin)
                if part is not None and ob.area.distance(part) < margin:
                    return f"crosses obstacle {ob.id} (margin {margin:g} m) on leg {k + 1}"
        return None


def _within_heights(a: Vec3, b: Vec3, low: float, high: float) -> LineString | Point | None:
    """The horizontal trace of the part of segment a-b whose height lies in [low, high]."""
    dz = b[2] - a[2]
    if abs(dz) < 1e-12:
        if not low <= a[2] <= high:
            return None
        t0, t1 = 0.0, 1.0
    else:
        ta, tb = (low - a[2]) / dz, (high - a[2]) / dz
        t0, t1 = max(0.0, min(ta, tb)), min(1.0, max(ta, tb))
        if t0 > t1:
            return None
    p0 = (a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1]))
    p1 = (a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1]))
    return Point(p0) if p0 == p1 else LineString([p0, p1])


# ---- loading ----------------------------------------------------------------


def load_map(path: str | Path) -> WorldMap:
    """Read and validate the map at `path`; raises MapError naming what is wrong."""
    p = Path(path)
    try:
        raw = json.loads(p.read_text())
    except OSError as exc:
        raise MapError(f"map {p}: cannot read: {exc.strerror}") from None
    except ValueError as exc:
        raise MapError(f"map {p}: not valid JSON: {exc}") from None
    return parse_map(raw, str(p))


def parse_map(raw: object, where: str = "map") -> WorldMap:
    try:
        coll = _Collection.model_validate(raw)
    except ValidationError as exc:
        raise MapError(f"{where}: {_first_error(exc)}") from None
    fences: list[tuple[str, Fence]] = []
    obstacles: list[Obstacle] = []
    pads: list[Pad] = []
    starts: dict[str, tuple[float, float]] = {}
    seen: set[str] = set()
    for index, item in enumerate(coll.features):
        label = f"feature {index}" + (f" (id {item['id']!r})" if "id" in item else "")
        try:
            feature = _Feature.model_validate(item)
        except ValidationError as exc:
            raise MapError(f"{where}: {label}: {_first_error(exc)}") from None
        fid = str(feature.id) if feature.id is not None else f"{feature.properties.kind}{index}"
        if fid in seen:
            raise MapError(f"{where}: {label}: id: {fid!r} is used by an earlier feature")
        seen.add(fid)
        props, geom = feature.properties, feature.geometry
        try:
            if isinstance(props, _FenceProps):
                fences.append((label, Fence(_polygon(geom), props.floor, props.ceiling, props.walls)))
            elif isinstance(props, _ObstacleProps):
                obstacles.append(Obstacle(fid, _obstacle_area(geom, props), props.bottom, props.top))
            elif isinstance(props, _PadProps):
                x, y = _point(geom)
                pads.append(Pad(fid, props.mid, x, y))
            else:
                if props.drone in starts:
                    raise MapError(f"properties.drone: drone {props.drone!r} has an earlier start")
                starts[props.drone] = _point(geom)
        except MapError as exc:
            raise MapError(f"{where}: {label}: {exc}") from None
    if len(fences) != 1:
        raise MapError(f"{where}: needs exactly one feature of kind 'fence', found {len(fences)}")
    fence = fences[0][1]
    for drone, (x, y) in starts.items():
        if not fence.area.contains(Point(x, y)):
            raise MapError(
                f"{where}: start of drone {drone!r}: geometry: ({x:g}, {y:g}) is outside the fence"
            )
        for ob in obstacles:
            if ob.bottom <= 0.0 and ob.area.covers(Point(x, y)):
                raise MapError(f"{where}: start of drone {drone!r}: geometry: inside obstacle {ob.id!r}")
    return WorldMap(coll.name or Path(where).stem, fence, tuple(obstacles), tuple(pads), starts)


def _first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    field = ".".join(str(p) for p in err["loc"] if not isinstance(p, str) or not p.startswith("_"))
    return f"{field or 'top level'}: {err['msg']}"


def _polygon(geom: _PointGeometry | _PolygonGeometry) -> Polygon:
    if not isinstance(geom, _PolygonGeometry):
        raise MapError("geometry.type: a fence is a Polygon")
    rings = geom.coordinates
    if any(len(r) < 4 for r in rings):
        raise MapError("geometry.coordinates: a ring needs at least 4 positions (closed)")
    if any(r[0] != r[-1] for r in rings):
        raise MapError("geometry.coordinates: a ring must end where it starts (closed)")
    poly = Polygon(rings[0], rings[1:])
    if not poly.is_valid:
        raise MapError(f"geometry.coordinates: invalid polygon: {explain_validity(poly)}")
    if poly.area <= 0.0:
        raise MapError("geometry.coordinates: the polygon has no area")
    return shapely.normalize(poly)


def _obstacle_area(geom: _PointGeometry | _PolygonGeometry, props: _ObstacleProps) -> Polygon:
    if isinstance(geom, _PolygonGeometry):
        if props.size is not None:
            raise MapError("properties.size: only a Point obstacle (a box) has a size")
        return _polygon(geom)
    if props.size is None:
        raise MapError("properties.size: a Point obstacle is a box and needs size [dx, dy] in m")
    (x, y), (dx, dy) = geom.coordinates, props.size
    return box(x - dx / 2.0, y - dy / 2.0, x + dx / 2.0, y + dy / 2.0)


def _point(geom: _PointGeometry | _PolygonGeometry) -> tuple[float, float]:
    if not isinstance(geom, _PointGeometry):
        raise MapError("geometry.type: must be a Point")
    return geom.coordinates
