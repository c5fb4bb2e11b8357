from pathlib import Path

import pytest

from services.rrn.route import RouteError, RouteStore, load_route
from tests.rrn.helpers import L_END, L_ROUTE, write_route


def test_a_written_route_loads_back_with_every_step_and_the_end_pose(tmp_path: Path):
    route = write_route(tmp_path / "r.csv")
    assert [s.command.sdk_text() for s in route.steps] == ["takeoff", "forward 50", "cw 90", "forward 50"]
    assert [s.t for s in route.steps] == [0.0, 5.0, 8.0, 11.0]
    assert route.start_state == "ground"
    assert route.end == L_END
    assert route.end_pose_of(1) == L_ROUTE[2][2]
    assert route.end_pose_of(3) == L_END


def test_a_route_cut_short_without_end_row_still_loads(tmp_path: Path):
    route = write_route(tmp_path / "r.csv", end=None)
    assert len(route.steps) == 4 and route.end is None


@pytest.mark.parametrize(
    "bad_line, needle",
    [
        ("2,8.000,cw 999,0.500,0.000,0.800,0.0", "cw 999"),
        ("2,8.000,fly away,0.500,0.000,0.800,0.0", "fly away"),
        ("2,eight,cw 90,0.500,0.000,0.800,0.0", "t is not a number"),
        ("2,8.000,cw 90,0.500,0.000", "expected 7 fields"),
        ("7,8.000,cw 90,0.500,0.000,0.800,0.0", "step must be 2"),
        ("2,1.000,cw 90,0.500,0.000,0.800,0.0", "back in time"),
        ("2,8.000,cw 90,nan,0.000,0.800,0.0", "not a finite number"),
    ],
)
def test_a_corrupted_row_is_refused_with_file_and_line(tmp_path: Path, bad_line: str, needle: str):
    path = tmp_path / "r.csv"
    write_route(path)
    lines = path.read_text().splitlines()
    lines[4] = bad_line  # metadata, header, step 0, step 1, step 2 <- line 5
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RouteError) as err:
        load_route(path)
    assert f"{path}:5:" in str(err.value)
    assert needle in str(err.value)


def test_a_file_without_metadata_or_header_is_refused(tmp_path: Path):
    path = tmp_path / "r.csv"
    path.write_text("step,t,cmd,x,y,z,yaw\n0,0,takeoff,0,0,0,0\n")
    with pytest.raises(RouteError, match=r"r\.csv:1:"):
        load_route(path)


def test_a_ground_route_must_begin_with_takeoff(tmp_path: Path):
    with pytest.raises(RouteError, match="begin with takeoff"):
        write_route(tmp_path / "r.csv", rows=L_ROUTE[1:])


def test_last_names_the_route_recorded_last_whatever_its_name(tmp_path: Path):
    store = RouteStore(tmp_path, "1")
    write_route(store.path_of("zeta"), created=1_000_000.0)
    write_route(store.path_of("alpha"), created=2_000_000.0)
    assert store.names() == ["zeta", "alpha"]
    assert store.resolve("last").stem == "alpha"
    with pytest.raises(RouteError, match="no route 'zz'"):
        store.resolve("zz")
    with pytest.raises(RouteError, match="route name"):
        store.resolve("../x")
