"""Combine independent distance estimates weighted by their uncertainties.

Each estimate is ``(Z, sigma)`` in metres per object (``NaN`` = not available). Two estimates are
*consistent* when ``|Z_i - Z_j| <= 3 sqrt(s_i^2 + s_j^2)``. Per object:

* all available estimates consistent: the inverse-variance mean ``Z = sum(Z_i/s_i^2) / sum(1/s_i^2)``,
  ``sigma = 1/sqrt(sum 1/s_i^2)``;
* a conflict with a majority (e.g. ground contact and size prior agree, a depth model trained indoors
  does not): the estimates consistent with the best-supported one are combined, the others dropped
  (ties go to the nearer estimate);
* a conflict without a majority (two estimates that disagree): the **nearer** one, its sigma widened to
  half the spread (unknown is never safe, so a conflict resolves towards *near*).

``conflict`` flags the objects where an estimate was dropped.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

CONFLICT_SIGMAS = 3.0


def combine(estimates: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Z, sigma, conflict)``: per-object combined distance, its sigma and a conflict flag.

    Objects with no estimate get ``NaN`` for both.
    """
    if not estimates:
        raise ValueError("combine needs at least one estimate")
    z = np.stack([np.asarray(e[0], np.float64) for e in estimates])
    s = np.stack([np.asarray(e[1], np.float64) for e in estimates])
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(z) & np.isfinite(s) & (s > 0) & (z > 0)
    zf = np.where(ok, z, 0.0)
    sf = np.where(ok, s, 1.0)
    if len(z) > 1:
        # (K, K, N) pairwise consistency among available estimates
        cons = (np.abs(zf[:, None] - zf[None, :]) <= CONFLICT_SIGMAS * np.sqrt(sf[:, None] ** 2 + sf[None, :] ** 2))
        cons &= ok[:, None] & ok[None, :]
        support = cons.sum(axis=1)  # (K, N), 0 where unavailable
        # best-supported estimate; ties to the nearer (subtract a tiny nearness bonus)
        rank = support - zf / (zf.max(axis=0, keepdims=True) + 1.0) * 0.5
        rank = np.where(ok, rank, -np.inf)
        best = np.argmax(rank, axis=0)
        cols = np.arange(z.shape[1])
        keep = cons[best, :, cols].T  # (K, N): consistent with the best one
        keep &= ok
        conflict = (ok & ~keep).any(axis=0)
    else:
        keep, conflict = ok, np.zeros(z.shape[1], bool)
    w = np.where(keep, 1.0 / sf ** 2, 0.0)
    wsum = w.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        zc = np.where(wsum > 0, (w * zf).sum(axis=0) / wsum, np.nan)
        sc = np.where(wsum > 0, 1.0 / np.sqrt(wsum), np.nan)
    if conflict.any():
        # no majority: every available estimate stands alone; take the nearest, widen its sigma
        alone = conflict & (keep.sum(axis=0) == 1) & (ok.sum(axis=0) == 2)
        if alone.any():
            zn = np.where(ok, z, np.inf)
            near_i = np.argmin(zn, axis=0)
            cols = np.arange(z.shape[1])
            z_near, s_near = zn[near_i, cols], sf[near_i, cols]
            far = np.where(ok, z, -np.inf).max(axis=0)
            zc = np.where(alone, z_near, zc)
            sc = np.where(alone, np.maximum(s_near, (far - z_near) / 2.0), sc)
    return zc, sc, conflict
