"""Disparity colour map for display (seed 004 Fig. 6b: warm = near, cool = far; invalid black)."""

from __future__ import annotations

import numpy as np

from ..types import Disparity


def colorize_disparity(disparity: Disparity | np.ndarray, valid: np.ndarray | None = None,
                       max_disparity: float | None = None, colormap: int | None = None) -> np.ndarray:
    """``H x W x 3`` BGR uint8 image of a disparity map; invalid pixels are black.

    Disparity is scaled linearly from 0 to ``max_disparity`` (default: the 99th percentile of valid
    values) through ``colormap`` (default ``cv2.COLORMAP_TURBO``: red = large disparity = near).
    """
    import cv2

    if isinstance(disparity, Disparity):
        values, valid = disparity.values, disparity.valid
    else:
        values = np.asarray(disparity, np.float32)
        valid = np.isfinite(values) & (values > 0) if valid is None else np.asarray(valid, bool)
    if values.ndim != 2:
        from ..errors import InputError

        raise InputError(f"disparity must be HxW, got shape {values.shape}")
    if max_disparity is None:
        max_disparity = float(np.percentile(values[valid], 99)) if valid.any() else 1.0
    scale = 255.0 / max(float(max_disparity), 1e-6)
    img8 = np.clip(np.where(valid, values, 0) * scale, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(img8, cv2.COLORMAP_TURBO if colormap is None else colormap)
    out[~valid] = 0
    return out
