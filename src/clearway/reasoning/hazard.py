"""Ground-drop hazard from a nearness map (seed 002 §3.4), and a ground-plane variant.

Both work on ``H x W`` nearness (relative inverse depth, **1 = near**, ``NaN`` = no
data, e.g. sparse LiDAR); fractions are of the frame height / width.

``seed_ground_check`` is the seed's rule, exactly: the median nearness of the
*mid-centre* strip (rows 35-55 %, central 30 % of the width) and of the
*bottom-centre* strip (rows 75-95 %, same columns); a hazard when
``bottom - mid > threshold`` (``reasoning.hazard_threshold``). Sign: with 1 = near, the floor just in front
of the feet (bottom strip) is normally *nearer* than the mid strip, so the rule
fires when the mid strip is much *farther* than the bottom one - a drop, but also
an ordinary flat floor seen at a steep enough angle or an open corridor. It does
not fire when something near fills the mid strip (a wall, a person). See
docs/reasoning.md for the measurements on the shared depth ground truth.

``ground_plane_check`` is the consistency variant: on a flat floor, inverse depth
is an affine function of the image row (v-disparity), and that stays true after
any affine normalisation of inverse depth (MiDaS-style relative maps). It fits
``nearness = a * row + b`` to the row medians of the bottom strip, predicts the
mid strip from the fitted plane and flags a drop when the mid strip is farther
than the floor plane predicts by more than a *relative* threshold
(``(predicted - observed) / predicted > reasoning.plane_threshold``: the mid strip's inverse depth is
more than a quarter below the floor's). Rows where the plane predicts nearness
<= 0.05 (at or above the horizon) are not ground and are skipped; a bottom strip
whose row profile is not a line (R^2 < 0.5: an object, clutter) claims nothing.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

MID_ROWS = (0.35, 0.55)
BOTTOM_ROWS = (0.75, 0.95)
CENTER_COLS = (0.35, 0.65)  # the central 30 % of the width


@dataclass(frozen=True)
class GroundCheck:
    """Outcome of a ground-hazard check.

    Attributes:
        hazard: True when the ground is judged to drop away ahead.
        method: ``"seed"`` or ``"ground_plane"``.
        mid: median nearness of the mid strip (NaN when it has no data).
        bottom: median nearness of the bottom strip (NaN when it has no data).
        score: the compared quantity (seed: ``bottom - mid``; ground plane: predicted - observed mid).
        threshold: the threshold ``score`` was compared with.
        reason: short explanation.
    """

    hazard: bool
    method: str
    mid: float
    bottom: float
    score: float
    threshold: float
    reason: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("mid", "bottom", "score"):
            d[k] = None if not np.isfinite(d[k]) else round(float(d[k]), 4)
        return d


def _strip(nearness: np.ndarray, rows: tuple[float, float], cols: tuple[float, float], stride: int) -> np.ndarray:
    h, w = nearness.shape
    r1, r2 = int(rows[0] * h), max(int(rows[1] * h), int(rows[0] * h) + 1)
    c1, c2 = int(cols[0] * w), max(int(cols[1] * w), int(cols[0] * w) + 1)
    return nearness[r1:r2:stride, c1:c2:stride]


def _median(a: np.ndarray) -> float:
    a = a[np.isfinite(a)] if a.dtype.kind == "f" else a
    return float(np.median(a)) if a.size else float("nan")


def strip_medians(nearness: np.ndarray, stride: int = 1) -> tuple[float, float]:
    """``(mid, bottom)`` median nearness of the seed's two centre strips (NaN-aware)."""
    nearness = np.asarray(nearness)
    return (_median(_strip(nearness, MID_ROWS, CENTER_COLS, stride)),
            _median(_strip(nearness, BOTTOM_ROWS, CENTER_COLS, stride)))


def seed_ground_check(nearness: np.ndarray, threshold: float, stride: int) -> GroundCheck:
    """The seed 002 §3.4 rule: hazard when ``median(bottom) - median(mid) > threshold``."""
    mid, bottom = strip_medians(nearness, stride)
    if not (np.isfinite(mid) and np.isfinite(bottom)):
        return GroundCheck(False, "seed", mid, bottom, float("nan"), threshold, "no depth in a strip")
    score = bottom - mid
    hazard = bool(score > threshold)
    reason = (f"bottom strip {bottom:.2f} exceeds mid strip {mid:.2f} by {score:.2f} > {threshold:.2f}"
              if hazard else f"bottom - mid = {score:.2f} <= {threshold:.2f}")
    return GroundCheck(hazard, "seed", mid, bottom, score, threshold, reason)


def _row_medians(nearness: np.ndarray, rows: tuple[float, float], stride: int) -> tuple[np.ndarray, np.ndarray]:
    h = nearness.shape[0]
    r1, r2 = int(rows[0] * h), max(int(rows[1] * h), int(rows[0] * h) + 1)
    block = _strip(nearness, rows, CENTER_COLS, 1)[:, ::stride]
    idx = np.arange(r1, r2, dtype=np.float64)
    if block.dtype.kind == "f" and not np.isfinite(block).all():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows give NaN, dropped below
            med = np.nanmedian(block, axis=1)
    else:
        med = np.median(block, axis=1)
    ok = np.isfinite(med)
    return idx[ok], med[ok]


def ground_plane_check(nearness: np.ndarray, threshold: float, stride: int,
                       min_rows: int = 3, min_pred: float = 0.05, min_r2: float = 0.5) -> GroundCheck:
    """Ground-plane consistency: is the mid strip farther than the floor fitted in the bottom strip?

    ``score`` is the median over mid-strip rows of the *relative* nearness deficit
    ``(predicted - observed) / predicted`` (0 on a flat floor, 1 = infinitely far,
    negative = something nearer than the floor); a hazard when it exceeds ``threshold``.
    Rows whose predicted nearness is ``<= min_pred`` (at or near the horizon) are skipped.
    When the line explains less than ``min_r2`` of the bottom strip's row-to-row variance, the
    bottom strip is not a plane (an object surface, clutter) and no hazard is claimed.
    """
    nearness = np.asarray(nearness)
    h = nearness.shape[0]
    mid, bottom = strip_medians(nearness, stride)
    rb, nb = _row_medians(nearness, BOTTOM_ROWS, stride)
    rm, nm = _row_medians(nearness, MID_ROWS, stride)
    nan = float("nan")
    if len(rb) < min_rows or len(rm) == 0:
        return GroundCheck(False, "ground_plane", mid, bottom, nan, threshold, "not enough depth to fit the floor")
    a, b = np.polyfit(rb / h, nb, 1)
    if not a > 0:
        return GroundCheck(False, "ground_plane", mid, bottom, nan, threshold,
                           "bottom strip does not look like a floor (nearness does not grow downwards)")
    var = float(np.var(nb))
    r2 = 1.0 - float(np.var(nb - (a * rb / h + b))) / var if var > 0 else 0.0
    if r2 < min_r2:
        return GroundCheck(False, "ground_plane", mid, bottom, nan, threshold,
                           f"bottom strip is not planar (R^2 {r2:.2f} < {min_r2:.2f})")
    pred = a * (rm / h) + b
    below_horizon = pred > min_pred
    if not below_horizon.any():
        return GroundCheck(False, "ground_plane", mid, bottom, nan, threshold, "mid strip is above the horizon")
    score = float(np.median((pred[below_horizon] - nm[below_horizon]) / pred[below_horizon]))
    hazard = bool(score > threshold)
    reason = (f"mid strip is farther than the floor plane predicts by {score:.2f} > {threshold:.2f}"
              if hazard else f"floor plane consistent (deficit {score:.2f} <= {threshold:.2f})")
    return GroundCheck(hazard, "ground_plane", mid, bottom, score, threshold, reason)


def ground_check(nearness: np.ndarray, method: str, threshold: float, stride: int,
                 plane_threshold: float) -> GroundCheck | None:
    """Dispatch on ``method`` (``"seed" | "ground_plane" | "off"``; ``"off"`` gives ``None``).

    ``threshold`` is the seed rule's absolute nearness gap, ``plane_threshold`` the ground-plane
    check's relative deficit.
    """
    if method == "off":
        return None
    if method == "seed":
        return seed_ground_check(nearness, threshold, stride)
    if method == "ground_plane":
        return ground_plane_check(nearness, plane_threshold, stride)
    from ..errors import ConfigError

    raise ConfigError(f"unknown reasoning.hazard method {method!r}; use seed, ground_plane or off")


def metric_to_nearness(depth_m: np.ndarray) -> np.ndarray:
    """Metric depth (metres, NaN/0/inf = none) -> min-max normalised inverse depth, 1 = nearest, NaN = none.

    The same normalisation seed 002 §3.3 applies to MiDaS output, so ground truth can be
    fed to the hazard rules as if it were a monocular depth map.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(np.isfinite(z) & (z > 0), 1.0 / z, np.nan)
    ok = np.isfinite(inv)
    out = np.full(z.shape, np.nan, np.float32)
    if ok.any():
        lo, hi = inv[ok].min(), inv[ok].max()
        out[ok] = (inv[ok] - lo) / (hi - lo) if hi > lo else 1.0
    return out
