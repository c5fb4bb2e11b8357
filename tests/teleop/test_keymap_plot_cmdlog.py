"""The keymap table and its overrides, the track plot, the command log file."""

from __future__ import annotations

import csv

import pytest

from services.teleop.cmdlog import HEADER, CommandLog
from services.teleop.config import TeleopConfig
from services.teleop.keymap import Action, KeymapError, build_keymap
from services.teleop.plot import render_track
from services.teleop.view import footer, help_text


def test_default_keymap_is_the_thesis_table_plus_height():
    km = build_keymap()
    table = {
        "w": Action.FORWARD,
        "s": Action.BACK,
        "a": Action.LEFT,
        "d": Action.RIGHT,
        "e": Action.CW,
        "q": Action.CCW,
        "r": Action.UP,
        "f": Action.DOWN,
        "space": Action.STOP,
        "t": Action.TAKEOFF,
        "l": Action.LAND,
        "p": Action.EMERGENCY,
        "b": Action.BATTERY,
        "u": Action.RRN_REPEAT,
        "i": Action.RRN_ABORT,
        "delete": Action.RRN_STOP_RECORDING,
    }
    assert {k: km.action_for(k) for k in table} == table
    assert km.action_for("W") is Action.FORWARD  # caps lock or shift still flies
    assert km.action_for("z") is None


def test_config_overrides_replace_an_actions_keys_and_conflicts_are_refused():
    km = build_keymap({"emergency": ["x"], "forward": ["up", "W"]})
    assert km.action_for("x") is Action.EMERGENCY and km.action_for("p") is None
    assert km.action_for("up") is Action.FORWARD and km.action_for("w") is Action.FORWARD
    with pytest.raises(KeymapError, match="bound to both"):
        build_keymap({"land": ["t"]})
    with pytest.raises(KeymapError, match="unknown action"):
        build_keymap({"barrel_roll": ["x"]})


def test_help_lists_every_binding():
    rows = dict((d, k) for k, d in build_keymap().help_rows())
    assert (
        rows["forward"] == "W" and rows["stop (hover)"] == "Space" and rows["RRN: stop recording"] == "Delete"
    )


def test_track_is_drawn_top_down_with_x_up_and_y_left():
    # fly forward 1 m, then left 1 m: the path goes up, then left, and the arrow points left (yaw 90)
    pts = [(i / 10, 0.0) for i in range(11)] + [(1.0, i / 10) for i in range(1, 11)]
    grid = render_track(pts, 21, 11, yaw_deg=90.0)
    assert len(grid) == 11 and all(len(r) == 21 for r in grid)
    ((r0, c0),) = [(r, row.index("o")) for r, row in enumerate(grid) if "o" in row]
    ((r1, c1),) = [(r, row.index("←")) for r, row in enumerate(grid) if "←" in row]
    assert r1 < r0 and c1 < c0


def test_empty_track_is_blank():
    assert render_track([], 10, 4) == [" " * 10] * 4


def test_command_log_rows_are_on_disk_as_soon_as_written(tmp_path):
    log = CommandLog(tmp_path, clock=lambda: 1700000000.25)
    log.write("1", "cmd", "takeoff", "tok-1")
    with open(log.path, newline="") as f:  # read before close: each line is flushed
        rows = list(csv.reader(f))
    assert rows == [
        list(HEADER),
        ["1700000000.250", "2023-11-14T22:13:20.250+00:00", "1", "cmd", "takeoff", "tok-1"],
    ]
    second = CommandLog(tmp_path, clock=lambda: 1700000000.25)
    assert second.path != log.path  # a second run in the same second gets its own file
    log.close()
    second.close()


def test_help_says_how_emergency_is_confirmed():
    assert "EMERGENCY stops the motors: press twice within 1 s" in help_text(build_keymap(), TeleopConfig())
    assert "EMERGENCY stops the motors: at once!" in help_text(
        build_keymap(), TeleopConfig(emergency_confirm=False)
    )


def test_footer_follows_the_keymap():
    assert "T take off" in footer(build_keymap()) and "L land" in footer(build_keymap())
    assert "X land" in footer(build_keymap({"land": ["x"]}))
