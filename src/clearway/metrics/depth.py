"""Depth quality metrics on valid ground-truth pixels: AbsRel, RMSE, delta < 1.25, Spearman rank.

Conventions: ``pred`` and ``gt`` are ``H x W`` depth maps that **grow with distance**
(metres for the GT). GT pixels are valid where finite and ``> 0`` (and inside
``[min_depth, max_depth]``) and, if given, where ``mask`` is True. For relative models use
``scaling="median"``: ``pred *= median(gt) / median(pred)`` over the valid pixels (the
usual protocol for scale-ambiguous monocular depth). An inverse-depth prediction (MiDaS,
Depth Anything, or clearway's nearness) is passed with ``pred_kind="inverse"`` and is turned
into depth as ``1 / pred`` first. Spearman's rank correlation (``scipy.stats.spearmanr``) is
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
    spearmanr = require("scipy.stats", "eval", "Spearman rank correlation").spearmanr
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
        scale = float(np.median(gv) / np.median(pv))
        pv = pv * scale
    elif scaling != "none":
        raise InputError(f"scaling must be 'median' or 'none', got {scaling!r}")
    ratio = np.maximum(pv / gv, gv / pv)
    rho = float(spearmanr(pv, gv).statistic) if pv.size > 1 and np.ptp(pv) > 0 and np.ptp(gv) > 0 else float("nan")
    return DepthMetrics(
        abs_rel=float(np.mean(np.abs(pv - gv) / gv)),
        rmse=float(np.sqrt(np.mean((pv - gv) ** 2))),
        delta1=float(np.mean(ratio < 1.25)),
        spearman=rho,
        n=int(pv.size),
        scale=scale,
    )
