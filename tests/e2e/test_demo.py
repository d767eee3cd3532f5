"""The demo's summary metrics (hand-computed cases) and the offline demo end to end."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from clearway.synthetic.scene import GTBox
from clearway.synthetic.summary import (
    action_is_safe,
    box_distance_errors,
    direction_of,
    distance_mae,
    grid_scores,
    navigation_scores,
    summarize,
)
from clearway.types import ObstacleGrid


def test_navigation_scores_on_a_small_confusion_matrix():
    """Safe = positive (seed 003 eq. 4.1-4.3): TP 3, TN 4, FP 1 (called safe, was unsafe), FN 2."""
    gt = [True] * 5 + [False] * 5
    pred = [True, True, True, False, False, True, False, False, False, False]
    s = navigation_scores(pred, gt)
    assert (s["tp"], s["tn"], s["fp"], s["fn"]) == (3, 4, 1, 2)
    assert s["accuracy"] == pytest.approx(7 / 10)
    assert s["fsr"] == pytest.approx(1 / 5)  # FP / (FP + TN): unsafe frames called safe
    assert s["fur"] == pytest.approx(2 / 5)  # FN / (FN + TP): safe frames called unsafe
    assert math.isnan(navigation_scores([True], [True])["fsr"])  # no unsafe frame: undefined, not 0


def test_grid_scores_and_distance_mae():
    gt = [ObstacleGrid(np.array([[1, 0], [0, 0]]), np.array([[2.0, np.nan], [np.nan, np.nan]])),
          ObstacleGrid(np.array([[1, 1], [0, 0]]), np.array([[3.0, 4.0], [np.nan, np.nan]]))]
    pred = [ObstacleGrid(np.array([[1, 0], [0, 1]]), np.array([[2.5, np.nan], [np.nan, 1.0]])),
            ObstacleGrid(np.array([[1, 1], [0, 0]]), np.array([[2.0, 4.5], [np.nan, np.nan]]))]
    s = grid_scores(pred, gt)
    assert s["cell_accuracy"] == pytest.approx(7 / 8)
    assert s["frame_accuracy"] == pytest.approx(1 / 2)
    assert s["precision"] == pytest.approx(3 / 4) and s["recall"] == pytest.approx(1.0)
    mae, n = distance_mae(pred, gt)
    assert n == 3 and mae == pytest.approx((0.5 + 1.0 + 0.5) / 3)
    with pytest.raises(ValueError):
        grid_scores(pred, gt[:1])


def test_action_mapping_and_box_matching():
    assert action_is_safe("slight_left") and not action_is_safe("turn_left") and not action_is_safe("stop")
    assert direction_of("caution") == "forward" and direction_of("turn_right") == "turn_right"
    gt = [GTBox(3, "box", (10, 10, 50, 50), 4.0, 3.8, 1600, True, False),
          GTBox(4, "pole", (100, 0, 110, 80), 2.0, 1.9, 800, True, True)]
    pred = [{"xyxy": [12, 10, 50, 52], "distance_m": 4.5}, {"xyxy": [100, 0, 111, 80], "distance_m": None},
            {"xyxy": [200, 0, 220, 20], "distance_m": 1.0}]
    assert box_distance_errors(pred, gt) == [pytest.approx(0.5)]


def test_summarize_counts_missing_grids_as_empty():
    from clearway.synthetic import generate_scene
    from clearway.synthetic.scene import StereoCameraSpec

    scene = generate_scene("corridor", 0, duration_s=0.2, camera=StereoCameraSpec(width=96, height=64, fps=10))
    perfect = [{"grid_raw": f.grid.to_dict(), "grid": f.grid.to_dict(),
                "decision": {"action": "forward" if f.navigation.safe else "stop"}} for f in scene]
    s = summarize(scene, perfect)
    assert s["grid_raw"]["cell_accuracy"] == 1.0 and s["navigation"]["accuracy"] == 1.0
    assert s["distance_mae_m"]["grid_smoothed"] == pytest.approx(0.0)
    vis = np.array([f.navigation.obstacle_visible for f in scene])
    anycell = np.array([f.grid.occupancy.any() for f in scene])
    assert s["visibility_accuracy"]["raw"] == pytest.approx((vis == anycell).mean())
    blind = summarize(scene, [{} for _ in scene])
    occupied = np.mean([f.grid.occupancy.mean() for f in scene])
    assert blind["grid_raw"]["cell_accuracy"] == pytest.approx(1 - occupied)
    assert blind["actions"] == {"stop": len(scene)}


# --------------------------------------------------------------------------- end to end


def test_demo_end_to_end(tmp_path):
    import cv2

    from clearway.cli.main import cli
    from clearway.synthetic import read_scene

    out = tmp_path / "demo"
    res = CliRunner().invoke(cli, ["demo", "--out", str(out), "--seconds", "1.5", "--width", "320", "--seed", "3"])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    scene = read_scene(out / "scene")
    n = len(scene)
    assert summary["frames"] == n and "grid_smoothed" in summary and str(out / "demo.mp4") in res.output
    # the annotated video plays and has every frame
    cap = cv2.VideoCapture(str(out / "demo.mp4"))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == n
    cap.release()
    # the summary is recomputed from the run's own log, not a constant
    lines = [json.loads(line) for line in (out / "demo.jsonl").read_text().splitlines() if line.strip()]
    records = [r for r in lines if r.get("kind", "frame") == "frame"]
    assert len(records) == n
    again = summarize(scene, records)
    for key in ("grid_raw", "grid_smoothed"):
        assert again[key]["cell_accuracy"] == pytest.approx(summary[key]["cell_accuracy"])
    assert again["navigation"]["accuracy"] == pytest.approx(summary["navigation"]["accuracy"])
    assert summary["grid_smoothed"]["cell_accuracy"] > 0.5
    stages = summary["stages"]
    assert any("stereo" in s or "disparity" in s for s in stages), stages
    if "speech" in summary["files"]:  # audio exactly when the speech gate let a held decision through
        spoken = [r for r in records if (r.get("extras") or {}).get("speech")]
        assert ((out / "guidance.wav").stat().st_size > 1000) == bool(spoken)


def test_demo_reports_an_unwritable_output_folder(tmp_path):
    from clearway.cli.main import cli

    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = CliRunner().invoke(cli, ["demo", "--out", str(blocker / "out"), "--seconds", "0.2"])
    assert res.exit_code == 2 and "cannot create the demo output folder" in res.output
