import subprocess
from pathlib import Path

from common.models import FlightState
from common.worldmap import load_map
from services.twin.plot import Track, closest_approach
from services.twin.recording import Recorder, TrajectoryRow
from tests.support import ROOT, run_module
from tests.twin.frames import T0


def trajectory(tmp_path: Path) -> Path:
    rec = Recorder(tmp_path, "1", clock=lambda: T0)
    path = rec.start()
    for k in range(20):
        rec.point(
            TrajectoryRow(
                t=T0 + k / 10,
                x=k * 0.05,
                y=0.0,
                z=0.8,
                yaw=0.0,
                vx=0.5,
                vy=0.0,
                vz=0.0,
                flight_state=FlightState.MOVING_FORWARDS,
                battery=90,
            )
        )
    rec.stop()
    return path


def run_plot(*args: str) -> subprocess.CompletedProcess[str]:
    return run_module("services.twin.plot", *args, timeout=60)


def test_plot_writes_a_png_with_truth_and_route(tmp_path: Path):
    traj = trajectory(tmp_path)
    truth = tmp_path / "truth.csv"
    truth.write_text("t,x,y,z\n" + "".join(f"{T0 + k / 10},{k * 0.051},0.01,0.8\n" for k in range(20)))
    route = tmp_path / "route.csv"
    route.write_text(
        '# rrn-route v1 {"id": "1"}\nstep,t,cmd,x,y,z,yaw\n0,0.0,takeoff,0,0,0,0\n'
        "1,2.0,forward 100,0,0,0.8,0\nend,4.0,,1.0,0,0.8,0\n"
    )
    out = tmp_path / "out.png"
    done = run_plot(str(traj), "--truth", str(truth), "--route", str(route), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_bad_truth_file_is_one_line_naming_the_line(tmp_path: Path):
    traj = trajectory(tmp_path)
    truth = tmp_path / "truth.csv"
    truth.write_text("t,x,y,z\n1,0,0,0\n2,zero,0,0\n")
    done = run_plot(str(traj), "--truth", str(truth), "-o", str(tmp_path / "o.png"))
    assert done.returncode == 2
    assert done.stderr.strip() == f"error: {truth}:3: x, y, z and t must be numbers"


def test_closest_approach_per_route_point():
    rows = [
        TrajectoryRow(
            t=T0 + k,
            x=k * 0.5,
            y=0.0,
            z=0.8,
            yaw=0.0,
            vx=0.0,
            vy=0.0,
            vz=0.0,
            flight_state=FlightState.HOVERING,
        )
        for k in range(5)
    ]
    route = Track(
        x=[0.0, 1.0, 2.0], y=[0.0, 0.3, 0.0], z=[0.8, float("nan"), 0.4], t=[0.0] * 3, labels=[""] * 3
    )
    assert [round(d, 3) for d in closest_approach(rows, route)] == [0.0, 0.3, 0.4]


def test_plot_with_a_map_draws_fence_obstacles_and_pads_under_several_tracks(tmp_path: Path):
    from services.twin.plot import MAP_GID, draw

    first = trajectory(tmp_path / "a")
    second = trajectory(tmp_path / "b")
    worldmap = load_map(ROOT / "deploy" / "room.geojson")
    fig = draw([first, second], worldmap=worldmap)
    top, side = fig.axes
    gids = {
        a.get_gid()
        for ax in (top, side)
        for a in ax.get_children()
        if (a.get_gid() or "").startswith(MAP_GID)
    }
    assert gids == {
        "map:fence:room",
        "map:obstacle:pillar",
        "map:obstacle:table",
        "map:pad:pad-1",
        "map:ceiling:room",
        "map:floor:room",
    }
    pillar = next(p for p in top.patches if p.get_gid() == "map:obstacle:pillar")
    # top-down: x forward up the page, y left to the left; the pillar is a 0.6 m box at (2.5, 0)
    corners = {(round(float(x), 2), round(float(y), 2)) for x, y in pillar.get_xy()}
    assert corners == {(-0.3, 2.2), (0.3, 2.2), (0.3, 2.8), (-0.3, 2.8)}
    assert sum(1 for line in top.get_lines() if (line.get_label() or "").startswith("twin ")) == 2
    assert top.get_title() == "top-down on map room"


def test_plot_command_with_a_map_writes_the_png_and_a_bad_map_is_one_line(tmp_path: Path):
    traj = trajectory(tmp_path)
    out = tmp_path / "map.png"
    done = run_plot(str(traj), "--map", str(ROOT / "deploy" / "room.geojson"), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = tmp_path / "bad.geojson"
    bad.write_text('{"type": "FeatureCollection", "features": []}')
    done = run_plot(str(traj), "--map", str(bad), "-o", str(tmp_path / "bad.png"))
    assert done.returncode == 2
    assert "needs exactly one feature of kind 'fence'" in done.stderr and done.stderr.count("\n") == 1
    assert not (tmp_path / "bad.png").exists()
