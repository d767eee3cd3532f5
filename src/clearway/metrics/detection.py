"""COCO-style detection metrics through ``faster-coco-eval`` (extra ``eval``).

``coco_map(gt, predictions)`` -> mAP@0.5 and mAP@0.5:0.95 (COCO 101-point interpolation,
all areas, maxDets 100). ``prf_at(...)`` -> precision, recall and F1 at one confidence
threshold and IoU 0.5 (greedy one-to-one matching per class, highest confidence first).
Boxes are pixel ``x1, y1, x2, y2`` in the image's own pixels; class ids are any consistent
integers (the detector's ids, which the ground truth must use too). Label files are read by
``clearway.eval.labels`` and a labelled folder is scored by ``clearway.eval.runners.eval_detection``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, require
from ..types import Detections


@dataclass
class GroundTruth:
    """Boxes of one image: ``xyxy`` pixels, ``class_id``, image size, optional ``iscrowd``."""

    xyxy: np.ndarray
    class_id: np.ndarray
    width: int
    height: int
    iscrowd: np.ndarray | None = None


def _coco_dicts(gts: Mapping[str, GroundTruth], preds: Mapping[str, Detections], categories: Sequence[int]):
    images, anns, dets = [], [], []
    ids = {k: i + 1 for i, k in enumerate(sorted(gts))}
    for key, gt in gts.items():
        iid = ids[key]
        images.append({"id": iid, "width": int(gt.width), "height": int(gt.height), "file_name": key})
        crowd = gt.iscrowd if gt.iscrowd is not None else np.zeros(len(gt.xyxy), int)
        for b, c, z in zip(gt.xyxy, gt.class_id, crowd):
            w, h = float(b[2] - b[0]), float(b[3] - b[1])
            anns.append({"id": len(anns) + 1, "image_id": iid, "category_id": int(c), "iscrowd": int(z),
                         "bbox": [float(b[0]), float(b[1]), w, h], "area": w * h})
    for key, det in preds.items():
        if key not in ids:
            raise InputError(f"prediction for '{key}' has no ground truth")
        for b, s, c in zip(det.xyxy, det.confidence, det.class_id):
            dets.append({"image_id": ids[key], "category_id": int(c), "score": float(s),
                         "bbox": [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])]})
    gt = {"images": images, "annotations": anns, "categories": [{"id": int(c), "name": str(c)} for c in categories]}
    return gt, dets


def coco_map(gts: Mapping[str, GroundTruth], preds: Mapping[str, Detections]) -> dict[str, float]:
    """``{"map50": ..., "map50_95": ...}`` over the images in ``gts`` (COCO evaluation)."""
    fce = require("faster_coco_eval", "eval", "COCO mAP")
    cats = sorted({int(c) for g in gts.values() for c in g.class_id} | {int(c) for d in preds.values()
                                                                         for c in d.class_id})
    gt, dets = _coco_dicts(gts, preds, cats)
    coco_gt = fce.COCO()
    coco_gt.dataset = gt
    coco_gt.createIndex()
    if not dets:
        return {"map50": 0.0, "map50_95": 0.0}
    coco_dt = coco_gt.loadRes(dets)
    ev = fce.COCOeval_faster(coco_gt, coco_dt, "bbox", print_function=lambda *a, **k: None)
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    return {"map50": float(ev.stats[1]), "map50_95": float(ev.stats[0])}


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    tl = np.maximum(a[:, None, :2], b[None, :, :2])
    br = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(br - tl, 0, None), axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None] - inter, 1e-9)


def prf_at(gts: Mapping[str, GroundTruth], preds: Mapping[str, Detections], conf: float = 0.25,
           iou: float = 0.5) -> dict[str, float]:
    """Precision, recall and F1 of the predictions with confidence >= ``conf`` (crowd GT ignored)."""
    tp = fp = fn = 0
    for key, gt in gts.items():
        det = preds.get(key, Detections.empty())
        det = det[det.confidence >= conf]
        keep = np.ones(len(gt.xyxy), bool) if gt.iscrowd is None else gt.iscrowd == 0
        g_xyxy, g_cls = gt.xyxy[keep], gt.class_id[keep]
        matched = np.zeros(len(g_xyxy), bool)
        order = np.argsort(-det.confidence, kind="stable")
        ious = _iou(det.xyxy, g_xyxy) if len(det) and len(g_xyxy) else np.zeros((len(det), len(g_xyxy)))
        for i in order:
            cand = np.nonzero((g_cls == det.class_id[i]) & ~matched & (ious[i] >= iou))[0] if len(g_xyxy) else []
            if len(cand):
                j = cand[np.argmax(ious[i, cand])]
                matched[j] = True
                tp += 1
            else:
                fp += 1
        fn += int((~matched).sum())
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * p * r / (p + r) if p + r else 0.0
    return {"precision": p, "recall": r, "f1": f1, "tp": tp, "fp": fp, "fn": fn, "conf": conf}
