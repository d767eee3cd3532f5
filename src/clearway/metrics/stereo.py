"""Stereo metrics: disparity EPE / bad-N / coverage, and per-object distance MAE / RMSE by range.

Conventions: disparities in pixels; ``gt_valid`` marks pixels with ground truth. *Coverage* is the
share of GT pixels where the prediction is valid. *EPE* (mean |d - d_gt|) and *bad-N* (share with
|d - d_gt| > N px) are over GT pixels **where the prediction is valid**; ``bad{N}_all`` counts
missing predictions as bad too (a dense-method comparable number). Distance errors are binned by
the **ground-truth** range (seed 004 Table 4: 0-30 m and 30-60 m).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InputError


def disparity_metrics(pred: np.ndarray, gt: np.ndarray, pred_valid: np.ndarray | None = None,
                      gt_valid: np.ndarray | None = None, thresholds: Sequence[float] = (1, 2, 3)) -> dict[str, float]:
    """``{"n_gt", "coverage", "epe", "bad{N}", "bad{N}_all"}`` for a predicted vs ground-truth disparity map.

    ``pred_valid`` defaults to finite, positive predictions; ``gt_valid`` to finite, positive GT.
    Raises :class:`InputError` on shape mismatch, no GT pixel, or no valid prediction on GT pixels.
    """
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if pred.shape != gt.shape:
        raise InputError(f"prediction {pred.shape} and ground truth {gt.shape} differ in shape")
    pv = np.isfinite(pred) & (pred > 0) if pred_valid is None else np.asarray(pred_valid, bool) & np.isfinite(pred)
    gv = np.isfinite(gt) & (gt > 0) if gt_valid is None else np.asarray(gt_valid, bool) & np.isfinite(gt)
    n_gt = int(gv.sum())
    if n_gt == 0:
        raise InputError("ground truth has no valid pixel")
    both = gv & pv
    n = int(both.sum())
    if n == 0:
        raise InputError("the predicted disparity has no valid pixel where ground truth exists")
    err = np.abs(pred[both] - gt[both])
    out: dict[str, float] = {"n_gt": float(n_gt), "coverage": n / n_gt, "epe": float(err.mean())}
    for t in thresholds:
        key = f"bad{t:g}"
        bad = int((err > t).sum())
        out[key] = bad / n
        out[f"{key}_all"] = (bad + n_gt - n) / n_gt
    return out


def distance_metrics(pred_m: Sequence[float], gt_m: Sequence[float],
                     bins: Sequence[tuple[float, float]] = ((0.0, 30.0), (30.0, 60.0))) -> dict[str, dict[str, float]]:
    """Per GT-range bin ``"lo-hi"`` (and ``"all"``): ``n``, ``unknown`` (NaN predictions), ``mae``, ``rmse``.

    Pairs with an unknown (NaN) prediction are counted in ``unknown`` and left out of the errors;
    a bin without known predictions has ``mae = rmse = NaN``.
    """
    pred = np.asarray(pred_m, np.float64).reshape(-1)
    gt = np.asarray(gt_m, np.float64).reshape(-1)
    if pred.shape != gt.shape:
        raise InputError(f"{pred.size} predicted distances for {gt.size} ground-truth distances")
    if not np.isfinite(gt).all():
        raise InputError("ground-truth distances must be finite")
    out: dict[str, dict[str, float]] = {}
    ranges = [(f"{lo:g}-{hi:g}", lo, hi) for lo, hi in bins] + [("all", -np.inf, np.inf)]
    for name, lo, hi in ranges:
        sel = (gt >= lo) & (gt < hi)
        known = sel & np.isfinite(pred)
        e = pred[known] - gt[known]
        out[name] = {
            "n": float(sel.sum()),
            "unknown": float((sel & ~np.isfinite(pred)).sum()),
            "mae": float(np.abs(e).mean()) if e.size else float("nan"),
            "rmse": float(np.sqrt((e**2).mean())) if e.size else float("nan"),
        }
    return out
