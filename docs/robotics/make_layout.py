"""Generate docs/robotics/clearway_foxglove_layout.json with the foxglove-sdk layout model.

    .venv/bin/python docs/robotics/make_layout.py   # rewrites the layout next to this file

Image (camera + boxes + decision text) on the left; on the right the obstacle grid in a top-down 3-D view
and the decision JSON. A test regenerates it and compares (tests/bridges/test_layout.py).
"""

from __future__ import annotations

import json
from pathlib import Path

OUT = Path(__file__).with_name("clearway_foxglove_layout.json")


def layout(prefix: str = "/clearway") -> dict:
    import foxglove.layouts as fl

    image = fl.ImagePanel(
        title="camera + detections",
        config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
            image_topic=f"{prefix}/image/compressed",
            annotations={f"{prefix}/image/annotations": fl.ImageAnnotationSettings(visible=True)})),
    )
    grid = fl.ThreeDeePanel(
        title="obstacle grid (row 0 = bottom of the image)",
        config=fl.ThreeDeeConfig(
            follow_tf="clearway_grid",
            camera_state=fl.ThreeDeeCameraState(distance=12.0, perspective=False, phi=0.0, target=(4.0, 3.0, 0.0)),
            topics={f"{prefix}/grid": fl.BaseRendererRosOccupancyGridTopicSettings(
                visible=True, color_mode="custom", min_color="#2b2b2bff", max_color="#e02020ff",
                unknown_color="#808080ff", alpha=0.9)}),
    )
    decision = fl.RawMessagesPanel(title="decision and warnings",
                                   config=fl.RawMessagesConfig(topic_path=f"{prefix}/decision.data", font_size=14))
    detections = fl.RawMessagesPanel(title="detections (metric poses)",
                                     config=fl.RawMessagesConfig(topic_path=f"{prefix}/detections_3d.detections"))
    content = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=image),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=2, content=grid),
            fl.SplitItem(proportion=1, content=decision),
            fl.SplitItem(proportion=1, content=detections),
        ])),
    ])
    return json.loads(fl.Layout(content=content).to_json())


if __name__ == "__main__":
    OUT.write_text(json.dumps(layout(), indent=2) + "\n", encoding="utf-8")
    print(OUT)
