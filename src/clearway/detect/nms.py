"""Non-maximum suppression (OpenCV's batched NMS) and the YOLO-head decode it usually follows.

Boxes are ``x1, y1, x2, y2`` pixels; scores in ``[0, 1]``.
"""

from __future__ import annotations

import cv2
import numpy as np


def xywh_to_xyxy(b: np.ndarray) -> np.ndarray:
    """``(N, 4)`` centre/size boxes -> corner boxes (same units)."""
    b = np.asarray(b, np.float32)
    half = b[:, 2:4] / 2
    return np.concatenate([b[:, 0:2] - half, b[:, 0:2] + half], axis=1)


def nms(xyxy: np.ndarray, scores: np.ndarray, class_id: np.ndarray | None, iou: float, max_det: int,
        score_threshold: float = 0.0) -> np.ndarray:
    """Indices of the boxes kept by NMS, best first.

    With ``class_id`` boxes only suppress boxes of their own class (class-aware NMS through
    ``cv2.dnn.NMSBoxesBatched``); without it, suppression is class-agnostic.
    """
    xyxy = np.asarray(xyxy, np.float32).reshape(-1, 4)
    n = len(xyxy)
    if n == 0:
        return np.zeros(0, np.int64)
    scores = np.asarray(scores, np.float32).reshape(-1)
    xywh = np.concatenate([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]], axis=1)
    if class_id is None:
        keep = cv2.dnn.NMSBoxes(xywh, scores, float(score_threshold), float(iou), top_k=int(max_det))
    else:
        keep = cv2.dnn.NMSBoxesBatched(xywh, scores, np.asarray(class_id, np.int32).reshape(-1),
                                       float(score_threshold), float(iou), top_k=0)
    keep = np.asarray(keep, np.int64).reshape(-1)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return keep[:max_det]


def decode_yolo(pred: np.ndarray, conf: float, iou: float, max_det: int,
                box_scale: float | tuple[float, float] = 1.0, multi_label: bool = False,
                agnostic: bool = False, max_candidates: int = 30000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode a YOLOv8/YOLO11 head ``(4 + nc, N)`` (rows ``cx, cy, w, h``, then class scores).

    ``box_scale`` multiplies the box rows (the input size for normalised heads, 1 for pixels;
    a pair scales x and y separately). ``multi_label`` keeps every class above ``conf`` per
    candidate (as ``ultralytics val`` does), otherwise only the best class.

    Returns ``xyxy`` (pixels of the model input), ``scores`` and ``class_id``.
    """
    pred = np.asarray(pred, np.float32)
    ci, ai, scores = select_candidates(pred[4:], conf, multi_label)
    return nms_candidates(pred[:4], ci, ai, scores, iou, max_det, box_scale, agnostic, max_candidates)


def select_candidates(cls: np.ndarray, above: float | int, multi_label: bool = False
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidates of a ``(nc, N)`` class-score block whose score is ``> above``: ``(class, anchor,
    score)``; the best class per anchor, or every class above with ``multi_label``. Works on real
    scores or, with ``above`` a code, on the stored codes of a quantised head."""
    if multi_label:
        ci, ai = np.nonzero(cls > above)
        return ci, ai, cls[ci, ai]
    best = cls.max(0)
    ai = np.nonzero(best > above)[0]
    return cls[:, ai].argmax(0), ai, best[ai]


def nms_candidates(box_rows: np.ndarray, ci: np.ndarray, ai: np.ndarray, scores: np.ndarray, iou: float,
                   max_det: int, box_scale: float | tuple[float, float] = 1.0, agnostic: bool = False,
                   max_candidates: int = 30000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest of :func:`decode_yolo`: boxes (real ``cx, cy, w, h`` rows ``(4, N)``) of the candidates
    ``ai``, scaled, to corners, then NMS. Returns ``xyxy``, ``scores`` and ``class_id``."""
    if len(scores) > max_candidates:
        top = np.argpartition(-scores, max_candidates)[:max_candidates]
        ci, ai, scores = ci[top], ai[top], scores[top]
    boxes = np.asarray(box_rows[:, ai], np.float32).T
    sx, sy = (box_scale, box_scale) if np.isscalar(box_scale) else box_scale
    if sx != 1.0 or sy != 1.0:
        boxes = boxes * np.array([sx, sy, sx, sy], np.float32)
    xyxy = xywh_to_xyxy(boxes)
    keep = nms(xyxy, scores, None if agnostic else ci, iou, max_det)
    return xyxy[keep], scores[keep], ci[keep].astype(np.int64)
