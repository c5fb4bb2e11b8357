"""The Foxglove app layout for the bridge's topics, built with the SDK's layout model.

    python -m services.viz.layout [--drone ID] [-o deploy/foxglove-layout.json]

A 3D panel (every drone in world, their trails and truth, rrn's routes, the map), plots of one
drone's state series, the events log of the fleet and tables of the drone's twin pose, driver
status and rrn status. The committed file
is this module's output for drone 1 (tests/viz/test_layout.py keeps it so).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import foxglove.layouts as fl

from common import keys
from services.viz.scene import LOG_TOPIC, SCENE_TOPIC, TF_TOPIC, WORLD, mirror_topic, pose_topic

LAYOUT_FILE = Path(__file__).resolve().parents[2] / "deploy" / "foxglove-layout.json"
PLOTTED = ("h", "tof", "bat", "vgx", "vgy", "vgz", "templ", "temph")


def layout(drone_id: str = "1") -> fl.Layout:
    state = mirror_topic(keys.state(drone_id))
    scene = fl.ThreeDeePanel(
        title="fleet",
        config=fl.ThreeDeeConfig(
            fixed_frame=WORLD,
            topics={
                SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                pose_topic(drone_id): fl.BaseRendererPoseTopicSettings(visible=True, type="arrow"),
            },
            layers={"grid": fl.BaseRendererGridLayerSettings()},
        ),
    )
    plots = fl.PlotPanel(
        title=f"drone {drone_id}: state",
        config=fl.PlotConfig(paths=[fl.PlotSeries(value=f"{state}.{name}") for name in PLOTTED]),
    )
    height = fl.PlotPanel(
        title=f"drone {drone_id}: twin height and speed",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value=f"{mirror_topic(keys.twin_pose(drone_id))}.{name}")
                for name in ("z", "vx", "vy", "vz")
            ]
        ),
    )
    events = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render=LOG_TOPIC))
    pose_table = fl.RawMessagesPanel(
        title=f"drone {drone_id}: twin pose and flight state",
        config=fl.RawMessagesConfig(topic_path=mirror_topic(keys.twin_pose(drone_id))),
    )
    driver = fl.RawMessagesPanel(
        title=f"drone {drone_id}: driver status",
        config=fl.RawMessagesConfig(topic_path=mirror_topic(keys.driver_status(drone_id))),
    )
    rrn = fl.RawMessagesPanel(
        title=f"drone {drone_id}: rrn status",
        config=fl.RawMessagesConfig(topic_path=mirror_topic(keys.rrn_status(drone_id))),
    )
    tree = fl.TransformTreePanel(title=TF_TOPIC)
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[fl.SplitItem(proportion=3, content=scene), fl.SplitItem(content=events)],
                    ),
                ),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(content=plots),
                            fl.SplitItem(content=height),
                            fl.SplitItem(
                                content=fl.TabContainer(
                                    tabs=[
                                        fl.TabItem(title="pose", content=pose_table),
                                        fl.TabItem(title="driver", content=driver),
                                        fl.TabItem(title="rrn", content=rrn),
                                        fl.TabItem(title="frames", content=tree),
                                    ]
                                )
                            ),
                        ],
                    ),
                ),
            ],
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m services.viz.layout", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--drone", default="1", help="the drone whose series the plots show (default 1)")
    parser.add_argument("-o", "--output", type=Path, default=LAYOUT_FILE, help=f"default {LAYOUT_FILE}")
    args = parser.parse_args()
    args.output.write_text(layout(keys.validate_id(args.drone)).to_json() + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
