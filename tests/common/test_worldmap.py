"""The map loader: the example map loads; a bad map is refused naming the feature and the field."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from common.worldmap import MapError, load_map, parse_map

ROOT = Path(__file__).resolve().parents[2]
ROOM = ROOT / "deploy" / "room.geojson"


def room() -> dict:
    return json.loads(ROOM.read_text())


def test_example_room_loads_with_fence_obstacles_pads_and_starts() -> None:
    m = load_map(ROOM)
    assert m.fence.ceiling == 2.5 and m.fence.walls
    assert [o.id for o in m.obstacles] == ["pillar", "table"]
    assert m.obstacles[0].area.bounds == (2.2, -0.3, 2.8, 0.3)  # the box around its point
    assert [(p.mid, p.x, p.y) for p in m.pads] == [(1, 1.0, 0.0)]
    assert m.start("2") == (0.0, 0.0) and m.start("9") is None


def test_distances_to_fence_and_nearest_obstacle() -> None:
    m = load_map(ROOM)
    w = m.whereabouts((0.0, 0.0, 1.0))
    assert w.fence == pytest.approx(1.0)  # 1 m from the wall behind (x = -1)
    assert w.obstacle_id == "pillar" and w.obstacle == pytest.approx(2.2)
    assert m.whereabouts((2.5, 0.0, 1.0)).obstacle == 0.0
    assert m.whereabouts((6.0, 0.0, 1.0)).fence == pytest.approx(-1.0)
    assert m.whereabouts((0.0, 0.0, 2.4)).fence == pytest.approx(0.1)  # the ceiling is nearest


def test_path_through_the_pillar_conflicts_and_a_clear_one_does_not() -> None:
    m = load_map(ROOM)
    reason = m.path_conflict([(0.0, 0.0, 1.0), (4.0, 0.0, 1.0)], 0.3)
    assert reason is not None and "obstacle pillar" in reason
    assert m.path_conflict([(0.0, 0.0, 1.0), (1.5, 0.0, 1.0)], 0.3) is None
    assert "fence" in (m.path_conflict([(0.0, 0.0, 1.0), (0.0, 3.5, 1.0)], 0.3) or "")
    # Over the table (top 0.75 m) at 1.5 m is clear; at 0.6 m it is not.
    assert m.path_conflict([(3.7, 0.5, 1.5), (3.7, 2.8 - 0.4, 1.5)], 0.3) is None
    assert "table" in (m.path_conflict([(3.7, 0.5, 0.6), (3.7, 2.2, 0.6)], 0.3) or "")


def _broken(edit) -> str:  # type: ignore[no-untyped-def]
    data = copy.deepcopy(room())
    edit(data)
    with pytest.raises(MapError) as info:
        parse_map(data, "room")
    return str(info.value)


def test_missing_height_names_feature_and_field() -> None:
    msg = _broken(lambda d: d["features"][1]["properties"].pop("top"))
    assert "feature 1 (id 'pillar')" in msg and "top" in msg


def test_top_below_bottom_is_refused() -> None:
    msg = _broken(lambda d: d["features"][2]["properties"].update(bottom=1.0, top=0.5))
    assert "feature 2 (id 'table')" in msg and "top 0.5 must be above bottom 1.0" in msg


def test_nan_and_infinity_are_refused_where_a_number_must_be_finite() -> None:
    msg = _broken(lambda d: d["features"][1]["properties"].update(top=float("nan")))
    assert "feature 1 (id 'pillar')" in msg and "finite" in msg
    msg = _broken(lambda d: d["features"][0]["properties"].update(ceiling=float("inf")))
    assert "feature 0 (id 'room')" in msg and "finite" in msg


def test_self_intersecting_fence_is_refused_with_shapely_reason() -> None:
    bow = [[[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0], [0.0, 0.0]]]
    msg = _broken(lambda d: d["features"][0]["geometry"].update(coordinates=bow))
    assert "feature 0 (id 'room')" in msg and "Self-intersection" in msg


def test_unclosed_ring_unknown_kind_and_typo_are_refused() -> None:
    msg = _broken(lambda d: d["features"][2]["geometry"]["coordinates"][0].pop())
    assert "feature 2" in msg and "closed" in msg
    msg = _broken(lambda d: d["features"][3]["properties"].update(kind="tree"))
    assert "feature 3 (id 'pad-1')" in msg and "properties" in msg
    msg = _broken(lambda d: d["features"][1]["properties"].update(hieght=2.0))
    assert "feature 1" in msg and "hieght" in msg


def test_box_without_size_and_two_fences_and_duplicate_ids_are_refused() -> None:
    msg = _broken(lambda d: d["features"][1]["properties"].pop("size"))
    assert "feature 1 (id 'pillar')" in msg and "properties.size" in msg
    msg = _broken(lambda d: d["features"].append(copy.deepcopy(d["features"][0]) | {"id": "other"}))
    assert "exactly one feature of kind 'fence', found 2" in msg
    msg = _broken(lambda d: d["features"][2].update(id="pillar"))
    assert "feature 2 (id 'pillar')" in msg and "earlier feature" in msg


def test_start_outside_fence_or_in_an_obstacle_is_refused() -> None:
    msg = _broken(lambda d: d["features"][4]["geometry"].update(coordinates=[9.0, 0.0]))
    assert "drone '1'" in msg and "outside the fence" in msg
    msg = _broken(lambda d: d["features"][4]["geometry"].update(coordinates=[2.5, 0.0]))
    assert "drone '1'" in msg and "inside obstacle 'pillar'" in msg


def test_unreadable_and_non_json_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="cannot read"):
        load_map(tmp_path / "none.geojson")
    bad = tmp_path / "bad.geojson"
    bad.write_text("{not json")
    with pytest.raises(MapError, match="not valid JSON"):
        load_map(bad)
