import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clearway.cli.main import cli
from clearway.config import load_config
from clearway.errors import InputError
from clearway.eval import labels as L
from clearway.eval import report as R
from clearway.eval import runners
from clearway.types import Action, Decision, Detections, Disparity, Frame, FrameResult, ObstacleGrid

from support.fake_stages import Oracle, ScaledDepth, write_config
from support.paths import shared_path

# --------------------------------------------------------------------------- detection: tiny known case


def tiny():
    gt = [L.DetectionSample(Path("a.jpg"), 100, 100, [[0, 0, 10, 10], [50, 50, 70, 70]], ["person"] * 2, [0, 0])]
    # 0.9 exact hit; 0.8 false positive; 0.3 hits the 2nd person at IoU 324/476 = 0.68
    pred = [runners.Prediction(np.array([[0, 0, 10, 10], [80, 80, 90, 90], [52, 52, 72, 72]], np.float32),
                               np.array([0.9, 0.8, 0.3]), ["person"] * 3)]
    return gt, pred


def test_map_tiny_known_case():
    gt, pred = tiny()
    m = runners.coco_detection_metrics(gt, pred, conf=0.5)
    # IoU 0.5: P/R points (1, .5), (.5, .5), (2/3, 1) -> interpolated 101-point AP = (51 * 1 + 50 * 2/3) / 101
    ap50 = (51 + 50 * 2 / 3) / 101
    assert m["map50"] == pytest.approx(ap50, abs=1e-6)
    # IoU 0.70..0.95 (6 of 10 thresholds): the 0.3 box is a miss -> AP = 51 / 101
    assert m["map50_95"] == pytest.approx((4 * ap50 + 6 * 51 / 101) / 10, abs=1e-6)
    # at conf 0.5 the kept boxes are the hit and the false positive
    assert (m["tp"], m["fp"], m["fn"]) == (1, 1, 1)
    assert m["precision"] == 0.5 and m["recall"] == 0.5 and m["f1"] == 0.5
    low = runners.coco_detection_metrics(gt, pred, conf=0.25)
    assert (low["tp"], low["fp"], low["fn"]) == (2, 1, 0) and low["f1"] == pytest.approx(0.8)


def test_map_crowd_regions_and_empty_predictions():
    gt = [L.DetectionSample(Path("a.jpg"), 100, 100, [[0, 0, 10, 10], [40, 40, 90, 90]], ["car", "car"], [0, 1])]
    pred = [runners.Prediction(np.array([[0, 0, 10, 10], [50, 50, 60, 60]], np.float32), np.array([0.9, 0.8]),
                               ["car", "car"])]
    m = runners.coco_detection_metrics(gt, pred, conf=0.5)
    assert m["map50"] == pytest.approx(1.0) and (m["tp"], m["fp"], m["fn"]) == (1, 0, 0)  # box in crowd: ignored
    none = runners.coco_detection_metrics(gt, [runners.Prediction(np.zeros((0, 4)), np.zeros(0), [])])
    assert none["map50"] == 0 and none["fn"] == 1
    with pytest.raises(InputError, match="2 predictions for 1 images"):
        runners.coco_detection_metrics(gt, pred * 2)


def test_eval_detection_on_real_coco_with_oracle():
    data = shared_path("data", "detection", "coco128_train2017_subset")
    _, samples = L.read_detection_dataset(data)
    r = runners.eval_detection(data, Oracle(samples), conf=0.25, progress=False)
    assert r.metrics["images"] == 40 and r.metrics["gt_boxes"] == 362
    assert r.metrics["map50"] == pytest.approx(1.0) and r.metrics["map50_95"] == pytest.approx(1.0)
    assert r.metrics["precision"] == 1.0 and r.metrics["recall"] == 1.0


def test_eval_detection_kitti_mapping_with_oracle():
    data = shared_path("data", "depth", "kitti_object")
    _, samples = L.read_detection_dataset(data)
    mapped = [L.DetectionSample(s.image, s.width, s.height, s.xyxy,
                                [runners.KITTI_TO_COCO.get(n, "Misc" if n != "DontCare" else n) for n in s.names],
                                s.ignore) for s in samples]
    r = runners.eval_detection(data, Oracle(mapped), progress=False)
    assert r.metrics["classes"] == ["car", "person", "truck"] and r.metrics["map50"] == pytest.approx(1.0)


# --------------------------------------------------------------------------- depth and stereo with stand-ins


def test_eval_depth_exact_with_stand_in():
    data = shared_path("data", "depth")
    samples = [s for s in L.read_depth_dataset(data) if s.registered][:3]
    r = runners.eval_depth(data, ScaledDepth(samples), limit=3, progress=False, scaling="none")
    assert r.metrics["images"] == 3 and r.metrics["scaling"] == "none"
    assert r.metrics["abs_rel"] == pytest.approx(0.1, abs=1e-5)
    assert r.metrics["delta1"] == 1.0 and r.metrics["spearman"] == pytest.approx(1.0)
    assert r.metrics["rmse"] > 0 and "skipped unregistered depth: nyu_raw/NYU" in r.notes[0]
    # median scaling (the default) removes the x1.1: the prediction becomes the GT itself
    med = runners.eval_depth(data, ScaledDepth(samples), limit=3, progress=False)
    assert med.metrics["abs_rel"] == pytest.approx(0.0, abs=1e-6) and med.metrics["rmse"] == pytest.approx(0, abs=1e-4)
    assert all(i["scale"] == pytest.approx(1 / 1.1) for i in med.items)
    assert [i["group"] for i in med.items] == ["outdoor"] * 3


def gt_disparity(data, offset=0.0):
    """A stand-in disparity method: the dataset's GT (+ offset px), pair by pair in reading order."""
    samples = iter(L.read_stereo_dataset(data))

    def fn(left, right, params):
        s = next(samples)
        g = s.gt()
        return Disparity(np.nan_to_num(g + offset), np.isfinite(g), s.geometry.focal_px, s.geometry.baseline_m,
                         s.geometry.doffs)

    return fn


def test_eval_stereo_exact_with_offset_gt():
    data = shared_path("data", "stereo", "middlebury2014_Q")
    r = runners.eval_stereo(data, None, gt_disparity(data, 0.5), bad_thresholds=(0.25, 1.0), limit=2, progress=False)
    assert r.metrics["epe"] == pytest.approx(0.5, abs=1e-5)
    assert r.metrics["bad0.25"] == 1.0 and r.metrics["bad1"] == 0.0 and r.metrics["coverage"] == 1.0
    # +0.5 px at Z = fB/(d+doffs) is a small metric error, below 5 cm at 1.5-4.6 m
    assert 0 < r.metrics["distance_mae_m"] < 0.05
    assert r.metrics["distance_by_range"] and r.metrics["distance_by_range"][0]["range_m"][0] >= 0


def test_eval_stereo_sgbm_on_middlebury():
    """A real disparity method (OpenCV SGBM, standing in for clearway.stereo) on Adirondack."""
    import cv2

    def sgbm(left, right, params):
        m = cv2.StereoSGBM_create(0, 80, 5, 8 * 3 * 25, 32 * 3 * 25, 1, 63, 10, 100, 32)
        d = m.compute(left, right).astype(np.float32) / 16
        return Disparity(d, d > 0, 1038.018, 0.176252, 53.271)

    r = runners.eval_stereo(shared_path("data", "stereo", "middlebury2014_Q"), None, sgbm, limit=1, progress=False)
    assert r.items[0]["name"] == "Adirondack"
    assert 0.3 < r.metrics["coverage"] <= 1.0 and r.metrics["epe"] < 5
    assert r.metrics["bad2"] < 0.5


def test_range_errors_by_hand():
    rows = runners.range_errors(np.array([1.0, 3.0, 12.0]), np.array([1.5, 2.0, 10.0]), (0, 2, 5, 20))
    assert [r["n"] for r in rows] == [1, 1, 1]
    assert rows[2]["mae"] == pytest.approx(2.0) and rows[0]["rmse"] == pytest.approx(0.5)
    assert rows[1]["median_ae"] == pytest.approx(1.0)


# --------------------------------------------------------------------------- grid / navigation


def make_results(n=12):
    """Per-frame predictions: raw flickers, smoothed is steady; decisions alternate by grid."""
    out = {}
    for i in range(n):
        raw = np.zeros((6, 8), bool)
        sm = np.zeros((6, 8), bool)
        if i >= 4:
            sm[2, 3] = True
            raw[2, 3] = i % 3 != 0  # frames 6 and 9 are raw misses
        action = Action.STOP if sm.any() else Action.FORWARD
        out[i] = FrameResult(Frame(np.zeros((4, 4, 3), np.uint8), index=i), grid_raw=ObstacleGrid(raw),
                             grid=ObstacleGrid(sm), decision=Decision(action, action.value))
    return out


def make_labels(n=12):
    labs = []
    for i in range(n):
        visible = i >= 4
        g = np.zeros((6, 8), bool)
        g[2, 3] = visible
        # frame 2 is labelled unsafe (a false safe), frame 11 safe (a false unsafe)
        safe = (not visible or i == 11) and i != 2
        labs.append(L.NavLabel(i, visible, safe, "forward" if safe else "stop", g, "outdoor" if i < 6 else "indoor"))
    return labs


def test_eval_grid_raw_vs_smoothed():
    r = runners.eval_grid(make_labels(), make_results())
    assert r.metrics["frame_raw"]["accuracy"] == pytest.approx(10 / 12)
    assert r.metrics["frame_smoothed"]["accuracy"] == 1.0
    assert r.metrics["cell_raw"]["fn"] == 2 and r.metrics["cell_smoothed"]["accuracy"] == 1.0
    assert r.series["raw"].sum() == 6 and r.series["gt"].sum() == 8


def test_eval_navigation_fsr_fur_per_scenario():
    r = runners.eval_navigation(make_labels(), make_results())
    o = r.metrics["overall"]
    # safe frames: 0,1,3,11 (4); predicted safe: 0-3 -> TP 3 (0,1,3), FP 1 (2), FN 1 (11), TN 7
    assert o["confusion"] == {"tp": 3, "fp": 1, "tn": 7, "fn": 1}
    assert o["false_safe_rate"] == pytest.approx(1 / 8) and o["false_unsafe_rate"] == pytest.approx(1 / 4)
    assert o["accuracy"] == pytest.approx(10 / 12) and o["direction_accuracy"] == pytest.approx(10 / 12)
    sc = r.metrics["scenarios"]
    assert sc["outdoor"]["false_safe_rate"] == pytest.approx(1 / 3) and sc["indoor"]["false_unsafe_rate"] == 1.0


def test_missing_predictions_named():
    res = make_results(5)
    with pytest.raises(InputError, match=r"nav.jsonl: no prediction for labelled frame\(s\) \[5, 6"):
        runners.eval_navigation(make_labels(), res, "nav.jsonl")


def test_cli_eval_grid_and_navigation_with_report(tmp_path):
    labels = L.write_navigation_labels(tmp_path / "nav.jsonl", make_labels())
    preds = tmp_path / "run.jsonl"
    preds.write_text("".join(json.dumps(r.to_dict()) + "\n" for r in make_results().values()))
    runner = CliRunner()
    res = runner.invoke(cli, ["eval", "grid", str(labels), "--predictions", str(preds), "--report",
                              str(tmp_path / "rep"), "--json", str(tmp_path / "g.json"), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "per frame, smoothed | 100.00 %" in res.output
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "00_grid_timeline.png").stat().st_size
    assert json.loads((tmp_path / "g.json").read_text())[0]["metrics"]["frame_raw"]["tp"] == 6
    res = runner.invoke(cli, ["eval", "navigation", str(labels), "--predictions", str(preds), "--report",
                              str(tmp_path / "nav"), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "| overall | 12 | 83.33 % | 12.50 % | 25.00 % |" in res.output
    assert (tmp_path / "nav" / "00_navigation_fsr_fur.png").is_file()


def test_cli_eval_runs_pipeline_on_label_images(tmp_path):
    import cv2

    img = np.full((60, 80, 3), 30, np.uint8)
    img[20:40, 30:50] = 255
    cv2.imwrite(str(tmp_path / "f.png"), img)
    rows = [{"frame": i, "obstacle_visible": True, "safe": False, "direction": "stop", "image": "f.png"}
            for i in range(6)]
    (tmp_path / "nav.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    cfg = write_config(tmp_path / "standin.toml")
    res = CliRunner().invoke(cli, ["eval", "navigation", str(tmp_path / "nav.jsonl"), "--config", str(cfg),
                                   "--no-progress"])
    assert res.exit_code == 0, res.output
    # the majority vote (N = 5, T = 3) needs 3 frames of evidence: frames 0 and 1 still go forward,
    # two false-safe frames out of 6 unsafe ones (the smoothing delay of seed 000 §III-D)
    assert "| overall | 6 | 66.67 % | 33.33 % | - | 66.67 % |" in res.output


def test_cli_eval_bad_input(tmp_path):
    (tmp_path / "nav.jsonl").write_text('{"frame": 0, "obstacle_visible": true, "safe": true}\n')
    res = CliRunner().invoke(cli, ["eval", "navigation", str(tmp_path / "nav.jsonl")])
    assert res.exit_code == 2 and "nav.jsonl:1: missing key(s) direction" in res.output
    (tmp_path / "ok.jsonl").write_text('{"frame": 0, "obstacle_visible": true, "safe": true, "direction": "stop"}\n')
    res = CliRunner().invoke(cli, ["eval", "grid", str(tmp_path / "ok.jsonl")])
    assert res.exit_code == 2 and "needs --predictions, --source" in res.output
    (tmp_path / "p.jsonl").write_text("{bad\n")
    res = CliRunner().invoke(cli, ["eval", "grid", str(tmp_path / "ok.jsonl"), "--predictions",
                                   str(tmp_path / "p.jsonl")])
    assert res.exit_code == 2 and "p.jsonl:1: not valid JSON" in res.output
    res = CliRunner().invoke(cli, ["eval", "detection", str(tmp_path)])
    assert res.exit_code == 2 and "needs --model" in res.output


def test_report_writes_all_plots(tmp_path):
    from clearway.bench import pipeline_bench as pb

    from support.fake_stages import write_config as wc

    cfg = load_config(wc(tmp_path / "s.toml"))
    bench = [pb.bench_config(cfg, "standin", n=5, warmup=1)]
    depth = runners.EvalResult("depth", "d", {"images": 1, "abs_rel": 0.1, "rmse": 1.0, "delta1": 0.9,
                                              "spearman": 0.8},
                               [{"name": "x", "gt_pixels": 3, "abs_rel": 0.1}],
                               {"gt": np.array([1.0, 2.0, 3.0]), "pred": np.array([1.1, 2.2, 2.9])})
    stereo = runners.EvalResult("stereo", "s", {"pairs": 1, "epe": 0.5, "bad1": 0.1, "distance_by_range":
                                                [{"range_m": [0, 2], "n": 3, "mae": 0.1, "rmse": 0.2}]},
                                [{"name": "p", "epe": 0.5, "bad1": 0.1}],
                                {"ranges": [{"range_m": [0, 2], "n": 3, "mae": 0.1, "rmse": 0.2}]})
    evals = [runners.eval_grid(make_labels(), make_results()), runners.eval_navigation(make_labels(), make_results()),
             depth, stereo]
    path = R.write_report(tmp_path / "rep", evals, bench, machine={"cpu": "test"})
    text = path.read_text()
    pngs = sorted(p.name for p in (tmp_path / "rep").glob("*.png"))
    assert pngs == ["00_grid_timeline.png", "01_navigation_fsr_fur.png", "02_depth_scatter.png",
                    "03_stereo_range.png", "bench_timing.png"]
    for name in pngs:
        assert f"]({name})" in text
        assert (tmp_path / "rep" / name).read_bytes()[:4] == b"\x89PNG"
    assert "| detector.inference |" in text.replace("|   detector", "| detector") and "Spearman" in text
    data = json.loads((tmp_path / "rep" / "results.json").read_text())
    assert len(data["evals"]) == 4 and data["bench"]["configs"][0]["frames"] == 5


# --------------------------------------------------------------------------- with other helpers' modules


def test_eval_detection_matches_detection_parity():
    """``clearway eval detection`` wiring (load_detector at the ultralytics-val settings, metrics.detection)
    reproduces docs/detection.md's parity numbers for YOLOv8n int8 TFLite on the COCO subset."""
    model = shared_path("models", "yolov8n_full_integer_quant.tflite")
    r = runners.eval_detection(shared_path("data", "detection", "coco128_train2017_subset"), model, progress=False)
    m = r.metrics
    assert m["format"] == "yolo" and m["images"] == 40 and m["gt_boxes"] == 362
    assert m["map50"] == pytest.approx(0.6239, abs=5e-4) and m["map50_95"] == pytest.approx(0.4419, abs=5e-4)
    assert m["precision"] == pytest.approx(0.638, abs=2e-3) and m["recall"] == pytest.approx(0.467, abs=2e-3)


def test_eval_depth_real_model():
    depth = pytest.importorskip("clearway.depth")
    est = depth.load_depth_estimator(shared_path("models", "fast_depth_224.tflite"))
    r = runners.eval_depth(shared_path("data", "depth", "tum_rgbd"), est, progress=False)
    assert -1 <= r.metrics["spearman"] <= 1


def test_eval_stereo_real_sgbm():
    pytest.importorskip("clearway.stereo")
    r = runners.eval_stereo(shared_path("data", "stereo", "middlebury2003"), load_config().stereo, progress=False)
    assert r.metrics["epe"] is not None and r.metrics["coverage"] > 0.3


def test_eval_synthetic_scene(tmp_path):
    synthetic = pytest.importorskip("clearway.synthetic")
    write = getattr(synthetic, "write_scene", None)
    if write is None:
        pytest.skip("clearway.synthetic has no write_scene")
    folder = write(tmp_path / "scene")
    results = runners.eval_scene(folder, load_config(write_config(tmp_path / "s.toml")), progress=False)
    assert results[-1].kind == "navigation" and results[-1].metrics["overall"]["n"] > 0


def test_eval_scene_real_stereo_pipeline(tmp_path):
    """A generated scene through the real stereo pipeline (scene calibration and grid switched on)."""
    from clearway.synthetic import generate_scene, write_scene
    from clearway.synthetic.scene import StereoCameraSpec

    scene = generate_scene("street", 0, nuisances=True, duration_s=0.5,
                           camera=StereoCameraSpec(width=192, height=108, fps=12))
    folder = write_scene(scene, tmp_path / "scene")
    grid, nav = runners.eval_scene(folder, load_config(), progress=False)
    n = len(scene)
    assert grid.kind == "grid" and grid.metrics["frames"] == n and "cell_smoothed" in grid.metrics
    assert grid.metrics["cell_raw"]["n"] == n * scene.rules.rows * scene.rules.cols
    labels = runners.scene_labels(scene)
    assert [lab.safe for lab in labels] == [f.navigation.safe for f in scene]
    assert {lab.scenario for lab in labels} <= {"nuisance", "clean"}
    c = nav.metrics["overall"]["confusion"]
    assert c["tp"] + c["fp"] + c["tn"] + c["fn"] == n and nav.metrics["positive_class"] == "safe"


def test_eval_stereo_num_disparities_auto_real_sgbm():
    data = shared_path("data", "stereo", "middlebury2014_Q")
    r = runners.eval_stereo(data, load_config().stereo, limit=1, progress=False, num_disparities="auto")
    assert r.items[0]["name"] == "Adirondack" and r.items[0]["num_disparities"] == 80  # ndisp 73 -> 80
    assert r.metrics["bad2"] < 0.1 and r.metrics["coverage"] > 0.8
    res = CliRunner().invoke(cli, ["eval", "stereo", str(data), "--num-disparities", "50", "--no-progress"])
    assert res.exit_code == 2 and "multiple of 16" in res.output


def test_eval_stereo_per_object_distance():
    data = shared_path("data", "stereo", "middlebury2014_Q")

    class TwoBoxes:
        def detect(self, image):
            return Detections([[100, 100, 200, 200], [400, 200, 500, 300]], [0.9, 0.8], [0, 0], {0: "thing"})

    r = runners.eval_stereo(data, None, gt_disparity(data), limit=1, progress=False, detector=TwoBoxes())
    assert r.metrics["objects"] == 2 and r.items[0]["objects"] == 2
    # exact disparity -> exact object distances
    assert all(abs(o["error_m"]) < 1e-4 for o in r.series["objects"])
    assert r.metrics["object_distance_by_range"][0]["mae"] < 1e-4
    assert 1.5 < r.series["objects"][0]["gt_m"] < 3.0  # Adirondack depth range 1.57-2.92 m
    assert "Per-object distance (2 objects)" in R.section(r)
