"""Depth quality metrics on valid ground-truth pixels: AbsRel, RMSE, delta < 1.25, Spearman rank.

Conventions: ``pred`` and ``gt`` are ``H x W`` depth maps that **grow with distance**
(metres for the GT). GT pixels are valid where finite and ``> 0`` (and inside
``[min_depth, max_depth]``) and, if given, where ``mask`` is True. For relative models use
``scaling="median"``: ``pred *= median(gt) / median(pred)`` over the valid pixels (the
usual protocol for scale-ambiguous monocular depth). An inverse-depth prediction (MiDaS,
Depth Anything, or clearway's nearness) is passed with ``pred_kind="inverse"`` and is turned
into depth as ``1 / pred`` first. The per-metric functions (:func:`abs_rel`, :func:`rmse`,
:func:`delta1`, :func:`spearman`) take arrays of already-valid pixels (what ``clearway.eval`` calls).
Spearman's rank correlation (``scipy.stats.spearmanr``) is
invariant to any monotone rescaling, so it measures depth *ordering* (seed 002 reports 0.83).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from ..errors import InputError, require


@dataclass(frozen=True)
class DepthMetrics:
    """Scores of one prediction against GT. ``n`` valid pixels; ``scale`` applied by median scaling."""

    abs_rel: float
    rmse: float
    delta1: float
    spearman: float
    n: int
    scale: float

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def _pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p, g = np.asarray(pred, np.float64).ravel(), np.asarray(gt, np.float64).ravel()
    if p.shape != g.shape:
        raise InputError(f"prediction has {p.size} values, GT {g.size}")
    if p.size == 0:
        raise InputError("no valid pixel to score")
    return p, g


def abs_rel(pred: np.ndarray, gt: np.ndarray) -> float:
    """``mean(|pred - gt| / gt)`` over already-valid pixels (1-D or same-shape arrays)."""
    p, g = _pair(pred, gt)
    return float(np.mean(np.abs(p - g) / g))


def rmse(pred: np.ndarray, gt: np.ndarray) -> float:
    """``sqrt(mean((pred - gt)^2))`` in GT units."""
    p, g = _pair(pred, gt)
    return float(np.sqrt(np.mean((p - g) ** 2)))


def delta1(pred: np.ndarray, gt: np.ndarray, threshold: float = 1.25) -> float:
    """Share of pixels with ``max(pred/gt, gt/pred) < threshold``."""
    p, g = _pair(pred, gt)
    return float(np.mean(np.maximum(p / g, g / p) < threshold))


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation (``scipy.stats.spearmanr``); NaN when either side is constant."""
    x, y = _pair(a, b)
    if x.size < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    stats = require("scipy.stats", "eval", "Spearman rank correlation")
    return float(stats.spearmanr(x, y).statistic)


def median_scale(pred: np.ndarray, gt: np.ndarray) -> float:
    """The median-scaling factor ``median(gt) / median(pred)`` for scale-ambiguous predictions."""
    p, g = _pair(pred, gt)
    return float(np.median(g) / np.median(p))


def valid_mask(gt: np.ndarray, mask: np.ndarray | None = None, min_depth: float = 1e-3,
               max_depth: float | None = None) -> np.ndarray:
    """GT pixels that carry a depth: finite, ``> min_depth``, ``<= max_depth`` and inside ``mask``."""
    g = np.asarray(gt, np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(g) & (g > min_depth)
        if max_depth is not None:
            ok &= g <= max_depth
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.shape != g.shape:
            raise InputError(f"mask has shape {m.shape}, GT {g.shape}")
        ok &= m
    return ok


def depth_metrics(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None, *,
                  pred_kind: Literal["depth", "inverse"] = "depth", scaling: Literal["median", "none"] = "median",
                  min_depth: float = 1e-3, max_depth: float | None = None) -> DepthMetrics:
    """AbsRel, RMSE (GT units), delta1 (share with ``max(p/g, g/p) < 1.25``) and Spearman on valid GT pixels.

    Raises :class:`InputError` for shape mismatches and when no valid GT pixel (with a finite,
    positive prediction) is left.
    """
    p = np.asarray(pred, np.float64)
    g = np.asarray(gt, np.float64)
    if p.shape != g.shape:
        raise InputError(f"prediction shape {p.shape} differs from GT shape {g.shape}")
    ok = valid_mask(g, mask, min_depth, max_depth)
    if not ok.any():
        raise InputError("ground truth has no valid pixel (all zero, NaN, inf or masked out)")
    pv, gv = p[ok], g[ok]
    if pred_kind == "inverse":
        with np.errstate(divide="ignore"):
            pv = np.where(pv > 0, 1.0 / pv, np.nan)
    elif pred_kind != "depth":
        raise InputError(f"pred_kind must be 'depth' or 'inverse', got {pred_kind!r}")
    keep = np.isfinite(pv) & (pv > 0)
    if not keep.any():
        raise InputError("prediction has no finite positive value on the valid GT pixels")
    pv, gv = pv[keep], gv[keep]
    scale = 1.0
    if scaling == "median":
        scale = median_scale(pv, gv)
        pv = pv * scale
    elif scaling != "none":
        raise InputError(f"scaling must be 'median' or 'none', got {scaling!r}")
    return DepthMetrics(abs_rel=abs_rel(pv, gv), rmse=rmse(pv, gv), delta1=delta1(pv, gv), spearman=spearman(pv, gv),
                        n=int(pv.size), scale=scale)
