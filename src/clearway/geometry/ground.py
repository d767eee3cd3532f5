"""Ground-contact distance: where an object touches a flat ground (Stein, Mano & Shashua, IEEE IV 2003).

For a level camera at height ``H`` the ground point imaged at row ``v`` is at forward distance
``Z = f * H / (v - v_h)`` (``v_h`` the horizon row). With a pitch ``theta`` (down positive) the exact
form used here is ``Z = H * (cos t - b sin t) / (b cos t + sin t)`` with ``b = (v - cy) / fy``,
which reduces to the level formula for ``theta = 0``.

A row at or above the horizon sees no ground: its distance is **unknown** (``NaN``), never negative or
infinite. Units: pixels in, metres out.
"""

from __future__ import annotations

import numpy as np

from .camera import CameraModel

MIN_DENOM = 1e-6


def ground_distance(camera: CameraModel, v: np.ndarray) -> np.ndarray:
    """Forward ego distance ``Z`` (metres) of the ground seen at rows ``v``; ``NaN`` at/above the horizon."""
    _, down, fwd = camera.rays(0.0, v)
    down = np.asarray(down, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(down > MIN_DENOM, camera.height_m * fwd / down, np.nan)
    return np.where(np.isfinite(z) & (z > 0), z, np.nan)


def ground_distance_sigma(camera: CameraModel, v: np.ndarray, row_sigma_px: float, horizon_sigma_px: float,
                          height_sigma_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Z, sigma_Z)`` metres: first-order error propagation of the contact row, horizon and height.

    ``dZ/dv = -H / (fy (b cos t + sin t)^2)``, so ``sigma_v^2 = row_sigma^2 + horizon_sigma^2`` gives
    ``sigma_Z ~ Z^2 sigma_v / (f H)`` for a level camera; the camera height adds ``Z * sigma_H / H``.
    """
    z = ground_distance(camera, v)
    _, down, _ = camera.rays(0.0, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        dzdv = camera.height_m / (camera.fy * np.asarray(down, np.float64) ** 2)
    sv2 = row_sigma_px ** 2 + horizon_sigma_px ** 2
    sigma = np.sqrt(dzdv ** 2 * sv2 + (z * height_sigma_m / camera.height_m) ** 2)
    return z, np.where(np.isfinite(z), sigma, np.nan)


def ground_row(camera: CameraModel, z: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ground_distance`: the image row of the ground at forward distance ``z`` (metres)."""
    _, v = camera.project(np.zeros_like(np.asarray(z, np.float64)), np.full(np.shape(z), camera.height_m), z)
    return v
