"""Metric depth from disparity and per-object distance (seed 004 §2.3).

``Z = f * B / (d + doffs)`` (metres; ``f`` in px, ``B`` in m, ``d`` and Middlebury's ``doffs`` in px).
An object's distance is ``Z`` of the **median** of the valid disparities inside its box shrunk about
its centre (``shrink = 0.5`` keeps the central half of width and height, as DepthAI's
``bbScaleFactor``), so background and occlusion at the edges do not pull it. With fewer than
``min_valid_px`` valid pixels the distance is unknown (``NaN``), never a guess.

Its uncertainty: the disparity spread in the same box, ``sigma_d = 1.4826 * MAD`` (px; the robust
standard deviation, at least :data:`SIGMA_D_FLOOR_PX`, SGBM's 1/16 px step), propagated to depth by
``sigma_Z = Z^2 / (f * B) * sigma_d`` (first-order, from ``Z = f*B/d``).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..types import Detections, Disparity


def depth_from_disparity(d: np.ndarray | float, focal_px: float, baseline_m: float,
                         doffs: float = 0.0) -> np.ndarray:
    """``Z = f*B/(d + doffs)`` in metres; ``NaN`` where ``d + doffs <= 0`` or ``d`` is not finite."""
    if not (focal_px > 0 and baseline_m > 0):
        raise InputError(f"focal_px and baseline_m must be positive, got {focal_px}, {baseline_m}")
    d = np.asarray(d, dtype=np.float64) + doffs
    out = np.full(d.shape, np.nan)
    ok = np.isfinite(d) & (d > 0)
    out[ok] = focal_px * baseline_m / d[ok]
    return out


def disparity_from_depth(z: np.ndarray | float, focal_px: float, baseline_m: float,
                         doffs: float = 0.0) -> np.ndarray:
    """Inverse of :func:`depth_from_disparity`: ``d = f*B/Z - doffs`` (px)."""
    z = np.asarray(z, dtype=np.float64)
    return focal_px * baseline_m / z - doffs


def shrink_boxes(xyxy: np.ndarray, shrink: float, width: int, height: int) -> np.ndarray:
    """Boxes scaled by ``shrink`` about their centres, rounded to integer pixel bounds and clipped.

    Returns ``(N, 4)`` int64 ``x1, y1, x2, y2`` with exclusive ``x2, y2`` (numpy slice bounds); a box
    keeps at least one pixel when it overlaps the image.
    """
    if not 0 < shrink <= 1:
        raise InputError(f"box shrink factor must be in (0, 1], got {shrink}")
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    cx = (xyxy[:, 0] + xyxy[:, 2]) / 2
    cy = (xyxy[:, 1] + xyxy[:, 3]) / 2
    hw = (xyxy[:, 2] - xyxy[:, 0]) * shrink / 2
    hh = (xyxy[:, 3] - xyxy[:, 1]) * shrink / 2
    x1 = np.floor(cx - hw)
    y1 = np.floor(cy - hh)
    x2 = np.maximum(np.ceil(cx + hw), x1 + 1)
    y2 = np.maximum(np.ceil(cy + hh), y1 + 1)
    out = np.stack([x1, y1, x2, y2], 1)
    out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0, width)
    out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0, height)
    return out.astype(np.int64)


def box_disparities(disparity: Disparity, xyxy: np.ndarray, shrink: float) -> tuple[np.ndarray, np.ndarray]:
    """Per box: median valid disparity (px, ``NaN`` if none) and the number of valid pixels."""
    h, w = disparity.values.shape
    boxes = shrink_boxes(xyxy, shrink, w, h)
    med = np.full(len(boxes), np.nan, np.float64)
    count = np.zeros(len(boxes), np.int64)
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        vals = disparity.values[y1:y2, x1:x2][disparity.valid[y1:y2, x1:x2]]
        count[i] = vals.size
        if vals.size:
            med[i] = float(np.median(vals))
    return med, count


def object_distances(detections: Detections, disparity: Disparity, shrink: float,
                     min_valid_px: int, *, return_stats: bool = False):
    """Distance of each detection in metres (``NaN`` = unknown: fewer than ``min_valid_px`` valid pixels).

    With ``return_stats=True`` also returns ``(median_disparity_px, valid_count)`` arrays.
    """
    if len(detections) == 0:
        empty = np.zeros(0, np.float32)
        return (empty, empty.astype(np.float64), empty.astype(np.int64)) if return_stats else empty
    med, count = box_disparities(disparity, detections.xyxy, shrink)
    med = np.where(count >= min_valid_px, med, np.nan)
    dist = depth_from_disparity(med, disparity.focal_px, disparity.baseline_m, disparity.doffs).astype(np.float32)
    return (dist, med, count) if return_stats else dist


def box_depth_median(depth_m: np.ndarray, xyxy: np.ndarray, shrink: float,
                     min_valid_px: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Median of finite, positive depths (e.g. LiDAR) inside the same shrunken boxes; ``(median_m, count)``."""
    depth_m = np.asarray(depth_m, np.float64)
    h, w = depth_m.shape
    boxes = shrink_boxes(xyxy, shrink, w, h)
    med = np.full(len(boxes), np.nan)
    count = np.zeros(len(boxes), np.int64)
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        patch = depth_m[y1:y2, x1:x2]
        vals = patch[np.isfinite(patch) & (patch > 0)]
        count[i] = vals.size
        if vals.size >= min_valid_px:
            med[i] = float(np.median(vals))
    return med, count


SIGMA_D_FLOOR_PX = 1.0 / 16.0


def box_disparity_spread(disparity: Disparity, xyxy: np.ndarray, shrink: float) -> np.ndarray:
    """Per box: robust spread ``1.4826 * MAD`` of the valid disparities in the shrunken box, px
    (at least :data:`SIGMA_D_FLOOR_PX`; ``NaN`` without valid pixels)."""
    h, w = disparity.values.shape
    boxes = shrink_boxes(xyxy, shrink, w, h)
    out = np.full(len(boxes), np.nan, np.float64)
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        vals = disparity.values[y1:y2, x1:x2][disparity.valid[y1:y2, x1:x2]]
        if vals.size:
            out[i] = max(1.4826 * float(np.median(np.abs(vals - np.median(vals)))), SIGMA_D_FLOOR_PX)
    return out


def depth_sigma(z_m: np.ndarray | float, sigma_d_px: np.ndarray | float, focal_px: float,
                baseline_m: float) -> np.ndarray:
    """``sigma_Z = Z^2 / (f * B) * sigma_d`` in metres (``NaN`` where ``Z`` or ``sigma_d`` is unknown)."""
    if not (focal_px > 0 and baseline_m > 0):
        raise InputError(f"focal_px and baseline_m must be positive, got {focal_px}, {baseline_m}")
    z = np.asarray(z_m, np.float64)
    return z * z / (focal_px * baseline_m) * np.asarray(sigma_d_px, np.float64)
