"""Detector micro-benchmarks: ``run(quick) -> list[BenchRow]`` (used by ``clearway bench --micro``).

Rows:

* ``detect.yolo_decode_nms_8400``: decode + class-aware NMS of a YOLOv8 head with 8400
  candidates (target 1.5 ms median); baseline = the same decode with a plain numpy greedy
  NMS loop (the textbook reference), measured in the same call.
* per family fixture (when the model files are found under ``$CLEARWAY_FIXTURES/models`` or
  ``$CLEARWAY_MODEL_PATH``): ``detect.<family>.preprocess`` / ``.inference`` / ``.postprocess``
  on bus.jpg (``$CLEARWAY_ASSETS``) or a synthetic frame.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...detect.nms import decode_yolo, xywh_to_xyxy
from ...timing import BenchRow, measure

FIXTURES = {
    "yolo_tflite_int8": "yolov8n_full_integer_quant.tflite",
    "yolo_onnx_int8": "yolov8n_int8.onnx",
    "ssd": "ssd_mobilenet_v1_coco_quant.tflite",
    "fomo": "fomo_face_detection.tflite",
    "fastestdet": "FastestDet.onnx",
    "yolox": "yolox_nano.onnx",
}


def synthetic_head(n_obj: int = 12, n: int = 8400, nc: int = 80, seed: int = 0) -> np.ndarray:
    """A ``(4 + nc, n)`` YOLOv8-like head in input pixels: low background scores, clusters of
    overlapping candidates around ``n_obj`` objects (as a real head has)."""
    rng = np.random.default_rng(seed)
    pred = np.zeros((4 + nc, n), np.float32)
    pred[0:2] = rng.uniform(0, 640, (2, n))
    pred[2:4] = rng.uniform(8, 200, (2, n))
    pred[4:] = rng.uniform(0, 0.02, (nc, n))
    for _ in range(n_obj):
        idx = rng.choice(n, 40, replace=False)
        c = rng.integers(nc)
        centre, size = rng.uniform(50, 590, 2), rng.uniform(30, 300, 2)
        pred[0:2, idx] = centre[:, None] + rng.normal(0, 4, (2, 40))
        pred[2:4, idx] = size[:, None] * rng.uniform(0.9, 1.1, (2, 40))
        pred[4 + c, idx] = rng.uniform(0.3, 0.95, 40)
    return pred


def _greedy_nms(xyxy: np.ndarray, scores: np.ndarray, iou: float) -> list[int]:
    order = np.argsort(-scores)
    keep: list[int] = []
    while len(order):
        i = order[0]
        keep.append(int(i))
        rest = order[1:]
        tl = np.maximum(xyxy[i, :2], xyxy[rest, :2])
        br = np.minimum(xyxy[i, 2:], xyxy[rest, 2:])
        inter = np.prod(np.clip(br - tl, 0, None), axis=1)
        a = np.prod(xyxy[i, 2:] - xyxy[i, :2])
        b = np.prod(xyxy[rest, 2:] - xyxy[rest, :2], axis=1)
        order = rest[inter / (a + b - inter + 1e-9) <= iou]
    return keep


def reference_decode(pred: np.ndarray, conf: float = 0.25, iou: float = 0.45) -> np.ndarray:
    """Textbook decode: argmax over classes, threshold, per-class greedy NMS loop."""
    cls = pred[4:].argmax(0)
    score = pred[4:].max(0)
    m = score > conf
    boxes, s, c = xywh_to_xyxy(pred[:4, m].T), score[m], cls[m]
    keep = []
    for k in np.unique(c):
        idx = np.nonzero(c == k)[0]
        keep += [idx[j] for j in _greedy_nms(boxes[idx], s[idx], iou)]
    return boxes[keep]


def _find(name: str) -> Path | None:
    roots = [Path(os.environ.get("CLEARWAY_FIXTURES", Path.cwd().parent / "shared")) / "models"]
    roots += [Path(p) for p in os.environ.get("CLEARWAY_MODEL_PATH", "").split(os.pathsep) if p]
    for r in roots:
        if (r / name).is_file():
            return r / name
    return None


def _frame() -> np.ndarray:
    import cv2

    p = Path(os.environ.get("CLEARWAY_ASSETS", Path.cwd() / ".cache" / "assets")) / "bus.jpg"
    img = cv2.imread(str(p)) if p.is_file() else None
    if img is None:
        rng = np.random.default_rng(1)
        img = rng.integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    return img


def run(quick: bool = False) -> list[BenchRow]:
    runs, warm = (50, 5) if quick else (300, 20)
    rows: list[BenchRow] = []
    pred = synthetic_head()
    base = measure(lambda: reference_decode(pred), runs=max(runs // 5, 10), warmup=warm)
    ours = measure(lambda: decode_yolo(pred, 0.25, 0.45, 300), runs=runs, warmup=warm)
    rows.append(BenchRow("detect.yolo_decode_nms_8400", ours, baseline="numpy argmax + greedy NMS loop",
                         ratio=base.median / ours.median, target_ms=1.5,
                         note=f"{pred.shape[1]} candidates, 80 classes, conf 0.25, iou 0.45"))
    rows.append(BenchRow("detect.yolo_decode_nms_8400.reference", base, note="baseline of the row above"))
    from ...detect.factory import load_detector

    image = _frame()
    fam_runs = max(runs // 10, 10)
    for key, fname in FIXTURES.items():
        path = _find(fname)
        if path is None:
            continue
        try:
            det = load_detector(path, threads=2)
        except Exception as exc:  # a missing runtime must not stop the other rows
            rows.append(BenchRow(f"detect.{key}", measure(lambda: None, runs=1, warmup=0), note=f"skipped: {exc}"))
            continue
        prepared = det.preprocess(image)
        outputs = det.infer(prepared.inputs)
        pre = measure(lambda d=det: d.preprocess(image), runs=fam_runs, warmup=3)
        inf = measure(lambda d=det, p=prepared: d.infer(p.inputs), runs=fam_runs, warmup=3)
        post = measure(lambda d=det, o=outputs, p=prepared: d.postprocess(o, p), runs=fam_runs, warmup=3)
        note = f"{fname} on {image.shape[1]}x{image.shape[0]}"
        rows += [BenchRow(f"detect.{key}.preprocess", pre, note=note),
                 BenchRow(f"detect.{key}.inference", inf, note=note),
                 BenchRow(f"detect.{key}.postprocess", post, note=note)]
    return rows
