"""Obstacle-grid metrics: raw vs smoothed grids against ground truth (seed 000 Fig. 4).

Two levels, both with the **positive class = obstacle** (occupied cell / obstacle visible):

* per frame: the frame's prediction is "obstacle visible" when any cell is occupied, compared
  with a per-frame visibility label (seed 000 compares this "real visibility" over 142 frames:
  raw 74.65 % vs smoothed 88.03 % accuracy);
* per cell: every cell of every frame is one sample, compared with a GT grid of the same shape.

``accuracy = (TP+TN)/N``, ``precision = TP/(TP+FP)``, ``recall = TP/(TP+FN)``; ``NaN`` when a
denominator is 0. Grids are row-major ``rows x cols`` bool arrays (row 0 at the top).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError
from ..serialise import jsonable


@dataclass(frozen=True)
class BinaryScores:
    """Accuracy, precision and recall of binary predictions (positive = obstacle)."""

    n: int
    tp: int
    fp: int
    tn: int
    fn: int
    accuracy: float
    precision: float
    recall: float

    @classmethod
    def of(cls, predicted: np.ndarray, actual: np.ndarray) -> BinaryScores:
        p = np.asarray(predicted, dtype=bool)
        a = np.asarray(actual, dtype=bool)
        if p.shape != a.shape:
            raise InputError(f"prediction shape {p.shape} differs from ground truth shape {a.shape}")
        tp, fp = int((p & a).sum()), int((p & ~a).sum())
        tn, fn = int((~p & ~a).sum()), int((~p & a).sum())
        n = tp + fp + tn + fn

        def r(x: int, y: int) -> float:
            return x / y if y else math.nan

        return cls(n, tp, fp, tn, fn, r(tp + tn, n), r(tp, tp + fp), r(tp, tp + fn))

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        if math.isnan(p) or math.isnan(r) or p + r == 0:
            return math.nan
        return 2 * p * r / (p + r)

    def to_dict(self) -> dict[str, float | int | None]:
        d = {**asdict(self), "f1": self.f1}
        return jsonable(d)


def _stack(grids: Sequence[np.ndarray], what: str) -> np.ndarray:
    if len(grids) == 0:
        raise InputError(f"no {what} grids to evaluate")
    arr = [np.asarray(g, dtype=bool) for g in grids]
    shapes = {a.shape for a in arr}
    if len(shapes) != 1 or arr[0].ndim != 2:
        raise InputError(f"{what} grids must all be 2-D of one shape, got {sorted(shapes)}")
    return np.stack(arr)


def visibility(grids: Sequence[np.ndarray]) -> np.ndarray:
    """Per-frame "obstacle visible" flags: True where any cell of the frame's grid is occupied."""
    return _stack(grids, "predicted").reshape(len(grids), -1).any(axis=1)


def frame_scores(predicted_grids: Sequence[np.ndarray], visible: Sequence[bool]) -> BinaryScores:
    """Per-frame scores of grids against a visibility sequence (one bool per frame)."""
    vis = np.asarray(visible, dtype=bool).reshape(-1)
    if len(vis) != len(predicted_grids):
        raise InputError(f"{len(predicted_grids)} predicted grids for {len(vis)} visibility labels")
    return BinaryScores.of(visibility(predicted_grids), vis)


def cell_scores(predicted_grids: Sequence[np.ndarray], gt_grids: Sequence[np.ndarray]) -> BinaryScores:
    """Per-cell scores of grids against GT grids of the same shape (every cell of every frame counts)."""
    p = _stack(predicted_grids, "predicted")
    g = _stack(gt_grids, "ground-truth")
    if p.shape != g.shape:
        raise InputError(f"predicted grids {p.shape[1:]} x {len(p)} differ from GT grids {g.shape[1:]} x {len(g)}")
    return BinaryScores.of(p, g)


def cell_accuracy_map(predicted_grids: Sequence[np.ndarray], gt_grids: Sequence[np.ndarray]) -> np.ndarray:
    """``rows x cols`` float64 accuracy of each cell over the frames (where in the grid errors happen)."""
    p = _stack(predicted_grids, "predicted")
    g = _stack(gt_grids, "ground-truth")
    if p.shape != g.shape:
        raise InputError(f"predicted grids {p.shape} differ from GT grids {g.shape}")
    return (p == g).mean(axis=0)
