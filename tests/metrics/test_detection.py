"""COCO-style detection metrics, and mAP parity of clearway's YOLO decoding with `ultralytics val`."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from clearway.eval.labels import read_yolo_labels
from clearway.eval.runners import eval_detection
from clearway.metrics.detection import GroundTruth, coco_map, prf_at
from clearway.types import Detections

from support.paths import shared_path


def _gt():
    a = np.array([[0, 0, 100, 100], [200, 200, 300, 300]], np.float32)
    return {"a": GroundTruth(a, np.array([0, 1]), 400, 400),
            "b": GroundTruth(np.array([[50, 50, 150, 250]], np.float32), np.array([0]), 400, 400)}


def test_perfect_predictions_score_one():
    gts = _gt()
    preds = {k: Detections(g.xyxy, np.full(len(g.xyxy), 0.9), g.class_id) for k, g in gts.items()}
    m = coco_map(gts, preds)
    assert m["map50"] == pytest.approx(1.0) and m["map50_95"] == pytest.approx(1.0)
    assert prf_at(gts, preds)["f1"] == 1.0


def test_hand_computed_precision_recall_f1():
    gts = _gt()
    preds = {
        # a: one exact hit (class 0), one box of the wrong class over the class-1 object
        "a": Detections([[0, 0, 100, 100], [200, 200, 300, 300]], [0.9, 0.8], [0, 0]),
        # b: a shifted box with IoU 100*150/(100*200+100*200-100*150) = 0.6 -> a hit; a low-conf extra
        "b": Detections([[50, 100, 150, 300], [0, 0, 10, 10]], [0.7, 0.1], [0, 0]),
    }
    r = prf_at(gts, preds, conf=0.25)
    assert (r["tp"], r["fp"], r["fn"]) == (2, 1, 1)
    assert r["precision"] == pytest.approx(2 / 3) and r["recall"] == pytest.approx(2 / 3)
    m = coco_map(gts, preds)
    # class 0 ranking TP, FP, TP (FP below): precision 1 up to recall 0.5, then 2/3 up to recall 1;
    # COCO 101-point interpolation: (51 * 1 + 50 * 2/3) / 101. Class 1 missed: AP 0. Mean of both:
    assert m["map50"] == pytest.approx((51 + 50 * 2 / 3) / 101 / 2, abs=1e-6) and m["map50_95"] < m["map50"]


def test_yolo_labels_to_pixels(tmp_path):
    p = tmp_path / "l.txt"
    p.write_text("3 0.5 0.25 0.2 0.1\n")
    xyxy, class_id = read_yolo_labels(p, 200, 100)
    np.testing.assert_allclose(xyxy, [[80, 20, 120, 30]])
    assert class_id.tolist() == [3]


ULTRA_SNIPPET = """
import json, sys
from ultralytics import YOLO
r = YOLO(sys.argv[1], task="detect").val(data=sys.argv[2], imgsz=640, batch=1, device="cpu", plots=False,
                                        project=sys.argv[3], verbose=False)
print("RESULT" + json.dumps({"map50": float(r.box.map50), "map50_95": float(r.box.map)}))
"""


def _ultralytics_python():
    if importlib.util.find_spec("ultralytics") is not None:
        return sys.executable
    return os.environ.get("CLEARWAY_ULTRALYTICS_PYTHON")


@pytest.mark.slow
@pytest.mark.skipif(_ultralytics_python() is None,
                    reason="ultralytics is not importable (install the 'ultralytics' extra, or point "
                           "CLEARWAY_ULTRALYTICS_PYTHON at a python that has it)")
def test_map_parity_with_ultralytics_val(tmp_path):
    from clearway.detect import load_detector

    src = shared_path("data", "detection", "coco128_train2017_subset")
    model = shared_path("models", "yolov8n_full_integer_quant.tflite")
    # ultralytics writes a labels.cache beside the labels: give it a private copy of the folder
    (tmp_path / "ds" / "images").mkdir(parents=True)
    (tmp_path / "ds" / "labels").mkdir()
    for p in sorted((src / "images").glob("*.jpg")):
        (tmp_path / "ds" / "images" / p.name).symlink_to(p)
        (tmp_path / "ds" / "labels" / f"{p.stem}.txt").write_bytes((src / "labels" / f"{p.stem}.txt").read_bytes())
    names = [n for n in (src / "classes.txt").read_text().splitlines() if n.strip()]
    data = tmp_path / "data.yaml"
    data.write_text(f"path: {tmp_path / 'ds'}\ntrain: images\nval: images\nnames:\n"
                    + "".join(f"  {i}: {json.dumps(n)}\n" for i, n in enumerate(names)))
    env = dict(os.environ, YOLO_CONFIG_DIR=str(tmp_path / "cfg"), YOLO_OFFLINE="1")
    proc = subprocess.run([_ultralytics_python(), "-c", ULTRA_SNIPPET, str(model), str(data), str(tmp_path / "runs")],
                          capture_output=True, text=True, env=env, timeout=900)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")]
    assert line, proc.stdout[-2000:] + proc.stderr[-2000:]
    ultra = json.loads(line[0][6:])
    # ultralytics val settings: conf 0.001, iou 0.7, max_det 300, multi-label NMS
    det = load_detector(model, conf=0.001, iou=0.7, max_det=300, multi_label=True)
    ours = eval_detection(src, det, progress=False, fmt="yolo").metrics
    assert abs(ours["map50"] - ultra["map50"]) < 0.01, (ours, ultra)
    assert abs(ours["map50_95"] - ultra["map50_95"]) < 0.01, (ours, ultra)
