"""The committed Foxglove layout is the one the bridge's topics call for."""

from __future__ import annotations

import json

from services.viz.layout import LAYOUT_FILE, layout


def test_the_committed_layout_is_the_generated_one():
    assert json.loads(LAYOUT_FILE.read_text()) == json.loads(layout("1").to_json())


def test_the_layout_shows_the_scene_the_plots_and_the_events_of_the_bridge():
    text = LAYOUT_FILE.read_text()
    for topic in ("/viz/scene", "/viz/log", "/tello/1/state.h", "/tello/1/state.bat", "/tello/1/twin/pose"):
        assert f'"{topic}' in text, topic
    panels = {m for m in ("ThreeDee", "Plot", "Log", "RawMessages") if f'"panelType":"{m}"' in text}
    assert panels == {"ThreeDee", "Plot", "Log", "RawMessages"}
