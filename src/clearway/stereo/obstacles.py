"""Stereo obstacle map: pixels that stand above the ground plane and are nearer than a range.

Ground model (flat ground, small camera roll): in the *v-disparity* plane the ground is the line
``d(v) = a * (v - v0)`` (``d`` true disparity incl. ``doffs``, ``v`` image row, ``v0`` horizon row).
For a pinhole camera at height ``h`` looking level, ``a = B / h`` and ``v0 = cy``. A pixel ``(v, d)``
then stands ``height = B/a - (v - v0) * B / d`` metres above the ground (0 on the ground, ``h`` on
the horizon row). The line is fitted with RANSAC on the lower image (:func:`fit_ground`); when that
fails (no floor visible) the camera geometry (``camera_height_m``, level) is used, if known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Disparity


@dataclass(frozen=True)
class GroundLine:
    """``d(v) = slope * (v - horizon_row)`` in the v-disparity plane.

    Attributes:
        slope: ``a`` in px of disparity per image row (> 0).
        horizon_row: ``v0``, image row of the horizon (px, may lie outside the image).
        camera_height_m: ``B / a``.
        inlier_fraction: share of the sampled lower-image pixels on the line (1 for geometry).
        method: ``"vdisparity"`` or ``"geometry"``.
    """

    slope: float
    horizon_row: float
    camera_height_m: float
    inlier_fraction: float = 1.0
    method: str = "vdisparity"

    def to_dict(self) -> dict[str, float | str]:
        return {"slope": round(self.slope, 5), "horizon_row": round(self.horizon_row, 2),
                "camera_height_m": round(self.camera_height_m, 3),
                "inlier_fraction": round(self.inlier_fraction, 3), "method": self.method}


def ground_from_geometry(disparity: Disparity, camera_height_m: float, cy: float) -> GroundLine:
    """The ground line of a level camera ``camera_height_m`` above flat ground, principal row ``cy``."""
    return GroundLine(disparity.baseline_m / camera_height_m, float(cy), float(camera_height_m), 1.0, "geometry")


def fit_ground(disparity: Disparity, lower_fraction: float = 0.5, tol_px: float = 1.0, iterations: int = 128,
               max_points: int = 2000, height_range_m: tuple[float, float] = (0.1, 5.0),
               min_inlier_fraction: float = 0.2, min_row_span: float = 0.15, seed: int = 0) -> GroundLine | None:
    """RANSAC fit of the ground line on the lower ``lower_fraction`` of the image; ``None`` if implausible.

    Accepted only when the camera height ``B/a`` lies in ``height_range_m``, at least
    ``min_inlier_fraction`` of the sampled pixels are inliers (|residual| < ``tol_px``) and the inliers
    span ``min_row_span`` of the image height.
    """
    h, _ = disparity.values.shape
    top = int(h * (1 - lower_fraction))
    vv, _uu = np.nonzero(disparity.valid[top:])
    if vv.size < 50:
        return None
    rng = np.random.default_rng(seed)
    if vv.size > max_points:
        pick = rng.choice(vv.size, max_points, replace=False)
        vv, _uu = vv[pick], _uu[pick]
    v = (vv + top).astype(np.float64)
    d = disparity.values[v.astype(np.int64), _uu].astype(np.float64) + disparity.doffs
    i = rng.integers(0, v.size, iterations)
    j = rng.integers(0, v.size, iterations)
    dv = v[j] - v[i]
    ok = np.abs(dv) >= 2
    if not ok.any():
        return None
    a = (d[j] - d[i])[ok] / dv[ok]
    b = d[i][ok] - a * v[i][ok]
    B = disparity.baseline_m
    lo, hi = B / height_range_m[1], B / height_range_m[0]
    plausible = (a > lo) & (a < hi)
    if not plausible.any():
        return None
    a, b = a[plausible], b[plausible]
    counts = (np.abs(d[None, :] - (a[:, None] * v[None, :] + b[:, None])) < tol_px).sum(1)
    k = int(np.argmax(counts))
    inl = np.abs(d - (a[k] * v + b[k])) < tol_px
    a_ref, b_ref = np.polyfit(v[inl], d[inl], 1) if inl.sum() >= 10 else (a[k], b[k])
    if not lo < a_ref < hi:
        a_ref, b_ref = a[k], b[k]
    inl = np.abs(d - (a_ref * v + b_ref)) < tol_px
    frac = float(inl.mean())
    span = (v[inl].max() - v[inl].min()) / h if inl.any() else 0.0
    if frac < min_inlier_fraction or span < min_row_span:
        return None
    return GroundLine(float(a_ref), float(-b_ref / a_ref), float(B / a_ref), frac, "vdisparity")


def height_above_ground(disparity: Disparity, ground: GroundLine) -> np.ndarray:
    """``H x W`` float32 height of every valid pixel above the ground line, metres (``NaN`` where invalid)."""
    h, w = disparity.values.shape
    dd = disparity.values.astype(np.float64) + disparity.doffs
    rows = np.arange(h, dtype=np.float64)[:, None]
    out = np.full((h, w), np.nan, np.float32)
    valid = disparity.valid
    height = disparity.baseline_m / ground.slope - (rows - ground.horizon_row) * disparity.baseline_m / \
        np.where(valid, dd, 1.0)
    out[valid] = height[valid]
    return out


def obstacle_map(disparity: Disparity, max_range_m: float, ground: GroundLine | None,
                 min_height_m: float, max_height_m: float) -> np.ndarray:
    """``H x W`` float32 map, 1 = obstacle: valid, nearer than ``max_range_m`` and (with a ground line)
    between ``min_height_m`` and ``max_height_m`` above the ground. Without a ground line every valid
    pixel in range counts (nothing can be removed)."""
    z = disparity.depth_m()
    with np.errstate(invalid="ignore"):
        mask = disparity.valid & (z < max_range_m)
        if ground is not None:
            hgt = height_above_ground(disparity, ground)
            mask &= (hgt > min_height_m) & (hgt < max_height_m)
    return mask.astype(np.float32)
