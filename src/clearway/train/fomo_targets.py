"""Pure numpy helpers of the FOMO-style trainer: centroid targets, augmentation and the metrics.

Conventions: images are ``S x S`` RGB uint8 (the whole frame resized, no crop, as the detector feeds
it); boxes are ``(class_id, x1, y1, x2, y2)`` in those model pixels; the target grid is
``S/8 x S/8`` int64, 0 = background, ``1 + class_id`` at the cell holding a box centroid.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

STRIDE = 8


def centroid_targets(boxes: np.ndarray, size: int, stride: int = STRIDE) -> np.ndarray:
    """``(S/stride, S/stride)`` int64 class grid: ``1 + class`` where a box centroid falls, else 0."""
    g = size // stride
    t = np.zeros((g, g), np.int64)
    for cid, x1, y1, x2, y2 in np.asarray(boxes, np.float64).reshape(-1, 5):
        cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
        if 0 <= cx < size and 0 <= cy < size:
            t[int(cy // stride), int(cx // stride)] = int(cid) + 1
    return t


def augment(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random horizontal flip, zoom 1.0-1.4 with a random offset, and brightness / contrast jitter."""
    s = image.shape[0]
    b = np.asarray(boxes, np.float64).reshape(-1, 5).copy()
    if rng.random() < 0.5:
        image = image[:, ::-1]
        b[:, [1, 3]] = s - b[:, [3, 1]]
    z = rng.uniform(1.0, 1.4)
    ox, oy = rng.uniform(0, s * (z - 1), 2)
    m = np.array([[z, 0, -ox], [0, z, -oy]], np.float64)
    image = cv2.warpAffine(np.ascontiguousarray(image), m, (s, s), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
    b[:, [1, 3]] = b[:, [1, 3]] * z - ox
    b[:, [2, 4]] = b[:, [2, 4]] * z - oy
    gain, bias = rng.uniform(0.7, 1.3), rng.uniform(-25, 25)
    image = np.clip(image.astype(np.float32) * gain + bias, 0, 255).astype(np.uint8)
    return image, b


def match_centroids(pred: list[tuple[int, float, float]], gt_boxes: np.ndarray) -> tuple[int, int, int]:
    """(TP, FP, FN): a predicted centroid is right when it lies inside a not yet matched GT box of its class
    (greedy, each GT box matched at most once; the smallest containing box first). Same units for both."""
    gt = np.asarray(gt_boxes, np.float64).reshape(-1, 5)
    used = np.zeros(len(gt), bool)
    tp = 0
    for cid, x, y in pred:
        inside = (~used) & (gt[:, 0] == cid) & (gt[:, 1] <= x) & (x <= gt[:, 3]) & (gt[:, 2] <= y) & (y <= gt[:, 4])
        if inside.any():
            idx = np.nonzero(inside)[0]
            area = (gt[idx, 3] - gt[idx, 1]) * (gt[idx, 4] - gt[idx, 2])
            used[idx[int(np.argmin(area))]] = True
            tp += 1
    return tp, len(pred) - tp, int((~used).sum())


def prf(tp: int, fp: int, fn: int) -> dict[str, float]:
    """Precision, recall, F1 (NaN when undefined)."""
    p = tp / (tp + fp) if tp + fp else math.nan
    r = tp / (tp + fn) if tp + fn else math.nan
    f = 2 * p * r / (p + r) if not (math.isnan(p) or math.isnan(r)) and p + r > 0 else math.nan
    return {"precision": p, "recall": r, "f1": f, "tp": tp, "fp": fp, "fn": fn}
