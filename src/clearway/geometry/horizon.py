"""Horizon estimation for a camera whose pitch is unknown or changes (head-mounted, hand-held).

Two cues, each giving the horizon row with a sigma (pixels of the frame):

* **vanishing point of straight edges** (:func:`horizon_from_lines`): lines that are horizontal in
  the world (lane markings, kerbs, wall/floor edges, wall tops, window rows) meet on the horizon,
  above the ground lines and below the overhead ones. Segments from
  ``cv2.HoughLinesP`` on Canny edges, between 15 and 75 degrees from the image horizontal (vertical
  edges never meet on the horizon, near-horizontal ones meet anywhere), are intersected pairwise for
  one left- and one right-leaning segment; the vanishing point is the intersection that the greatest
  length of segments points at (lines within 1 % of the width, RANSAC-style consensus), refined by
  least squares over its supporting lines; at least three lines, of both leanings, must support it.
  Its sigma is twice the robust spread of the lines about the point, at least 2 % of the height;
* **objects on the ground** (:func:`horizon_from_objects`): an upright object of known height
  ``H_o`` standing on the ground, with box height ``h`` and bottom ``y_b``, puts the horizon at
  ``y_b - h * H_c / H_o`` for a camera at height ``H_c`` (Hoiem, Efros & Hebert, "Putting objects in
  perspective", CVPR 2006); it does not need the focal length.

:class:`HorizonEstimator` smooths the cues over frames with a one-dimensional Kalman filter (random
walk of ``rate_px_s`` per sqrt-second) that relaxes towards the configured horizon, so with no
cue it falls back to the configured value. ``confidence`` is ``1 - sigma / prior_sigma``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..config import GeometryConfig, field_default
from .priors import priors_for

MIN_ANGLE_DEG, MAX_ANGLE_DEG = 15.0, 75.0
CONSENSUS_FRAC = 0.01  # a segment supports a vanishing point its line passes within 1 % of the width
MIN_SIGMA_FRAC = 0.02  # a vanishing-point row is never trusted to better than 2 % of the frame height
WORK_WIDTH = 320  # lines are found on a copy this wide (speed: ~1-3 ms; the row is rescaled back)


@dataclass(frozen=True)
class HorizonCue:
    """One horizon measurement: ``row`` (pixels), ``sigma`` (pixels), ``n`` pieces of evidence."""

    row: float
    sigma: float
    n: int
    source: str

    def to_dict(self) -> dict:
        return {"row": round(self.row, 2), "sigma": round(self.sigma, 2), "n": self.n, "source": self.source}


def line_segments(image: np.ndarray) -> np.ndarray:
    """``(M, 4)`` segments ``x1 y1 x2 y2`` in pixels of ``image`` (BGR or grey) from Canny + HoughLinesP."""
    import cv2

    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h, w = grey.shape
    scale = min(1.0, WORK_WIDTH / w)
    small = cv2.resize(grey, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA) \
        if scale < 1.0 else grey
    small = cv2.GaussianBlur(small, (5, 5), 0)
    edges = cv2.Canny(small, 50, 150)
    min_len = max(10, int(0.06 * small.shape[1]))
    lines = cv2.HoughLinesP(edges, 1, np.pi / 180, threshold=max(15, min_len // 2), minLineLength=min_len,
                            maxLineGap=max(3, min_len // 4))
    if lines is None:
        return np.zeros((0, 4))
    return lines.reshape(-1, 4).astype(np.float64) / scale


def horizon_from_lines(image: np.ndarray, segments: np.ndarray | None = None, max_pairs: int = 4000,
                       below_row: float | None = None) -> HorizonCue | None:
    """Horizon row from the vanishing points of left/right-leaning segments; ``None`` when too few.

    ``below_row`` splits the segments: one reaching below it is a ground line (lane marking, kerb,
    floor edge) whose vanishing point must lie above it; one wholly above it an overhead line (wall
    top, ceiling edge, roof line) whose vanishing point must lie below it. The stage passes the
    configured horizon minus 10 % of the frame height; default half the height.
    """
    h, w = image.shape[:2]
    seg = line_segments(image) if segments is None else np.asarray(segments, np.float64).reshape(-1, 4)
    if len(seg) < 2:
        return None
    dx, dy = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
    ang = np.degrees(np.arctan2(np.abs(dy), np.abs(dx)))
    keep = (ang >= MIN_ANGLE_DEG) & (ang <= MAX_ANGLE_DEG)
    seg, dx, dy = seg[keep], dx[keep], dy[keep]
    length = np.hypot(dx, dy)
    slope_sign = np.sign(dx * dy)  # >0: going down to the right (right side of a road), <0: left side
    left, right = np.nonzero(slope_sign < 0)[0], np.nonzero(slope_sign > 0)[0]
    if len(left) == 0 or len(right) == 0:
        return None
    # keep the longest segments of each side so the pair count stays bounded
    k = int(math.sqrt(max_pairs))
    left = left[np.argsort(-length[left])[:k]]
    right = right[np.argsort(-length[right])[:k]]
    i, j = np.meshgrid(left, right, indexing="ij")
    i, j = i.ravel(), j.ravel()
    # line through p + t*d: solve p_i + t d_i = p_j + s d_j
    px, py, qx, qy = seg[i, 0], seg[i, 1], seg[j, 0], seg[j, 1]
    cross = dx[i] * dy[j] - dy[i] * dx[j]
    ok = np.abs(cross) > 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((qx - px) * dy[j] - (qy - py) * dx[j]) / cross
    vx, vy = px + t * dx[i], py + t * dy[i]
    # a vanishing point lies beyond one end of each segment (above a ground line, below an overhead
    # one: a line never passes through its own vanishing point), and not far outside the frame
    ytop, ybot = np.minimum(seg[:, 1], seg[:, 3]), np.maximum(seg[:, 1], seg[:, 3])
    ground = ybot > (h / 2.0 if below_row is None else below_row)
    beyond = np.where(ground, ytop + 2.0, -np.inf), np.where(ground, np.inf, ybot - 2.0)
    beyond_i = (vy <= beyond[0][i]) | (vy >= beyond[1][i])
    beyond_j = (vy <= beyond[0][j]) | (vy >= beyond[1][j])
    ok &= np.isfinite(vx) & beyond_i & beyond_j & (vy > -0.5 * h) & (vx > -0.5 * w) & (vx < 1.5 * w)
    if ok.sum() < 1:
        return None
    vx, vy = vx[ok], vy[ok]
    # consensus: the candidate that the greatest length of segments points at (within 1 % of the width)
    nx, ny = -dy / length, dx / length  # unit normals of the segment lines
    dist = np.abs((vx[:, None] - seg[None, :, 0]) * nx[None, :] + (vy[:, None] - seg[None, :, 1]) * ny[None, :])
    side_ok = (vy[:, None] <= beyond[0][None, :]) | (vy[:, None] >= beyond[1][None, :])
    inlier = (dist < CONSENSUS_FRAC * w) & side_ok
    score = (inlier * length[None, :]).sum(axis=1)
    best = int(np.argmax(score))
    members = inlier[best]
    if members.sum() < 3 or not (members & (slope_sign < 0)).any() or not (members & (slope_sign > 0)).any():
        return None
    # refine: least-squares point of the inlier lines (weighted by length)
    A = np.stack([nx[members], ny[members]], axis=1) * np.sqrt(length[members])[:, None]
    b = (nx[members] * seg[members, 0] + ny[members] * seg[members, 1]) * np.sqrt(length[members])
    (px_, row), *_ = np.linalg.lstsq(A, b, rcond=None)
    resid = np.abs(np.stack([nx[members], ny[members]], axis=1) @ np.array([px_, row])
                   - (nx[members] * seg[members, 0] + ny[members] * seg[members, 1]))
    n = int(members.sum())
    # the row is as uncertain as the lines' spread about the point (>= 2 % of the frame height)
    sigma = max(MIN_SIGMA_FRAC * h, float(np.median(resid)) * 1.4826 * 2.0)
    row = float(row)
    if not 0 < row < h:
        return None
    return HorizonCue(row, sigma, n, "lines")


def horizon_from_objects(xyxy: np.ndarray, class_names: Sequence[str], camera_height_m: float, frame_height: int,
                         priors: Mapping[str, tuple[float, float]] | None = None,
                         row_sigma_px: float = field_default(GeometryConfig, "row_sigma_px"),
                         usable: np.ndarray | None = None) -> HorizonCue | None:
    """Horizon row from upright objects of known height standing on the ground; ``None`` when none fit."""
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    if len(xyxy) == 0:
        return None
    ho, so = priors_for([str(c) for c in class_names], priors)
    hpx = xyxy[:, 3] - xyxy[:, 1]
    ok = np.isfinite(ho) & (hpx > 4.0)
    if usable is not None:
        ok &= np.asarray(usable, bool)
    if not ok.any():
        return None
    k = camera_height_m / ho[ok]
    rows = xyxy[ok, 3] - hpx[ok] * k
    sig = np.sqrt((hpx[ok] * k * so[ok] / ho[ok]) ** 2 + row_sigma_px ** 2 * (1 + k ** 2))
    inside = (rows > -0.25 * frame_height) & (rows < frame_height)
    rows, sig = rows[inside], sig[inside]
    if len(rows) == 0:
        return None
    w = 1.0 / sig ** 2
    if len(rows) >= 3:  # drop cues > 3 MAD from the median (a sitting person, a child, a toy car)
        med = float(np.median(rows))
        mad = max(float(np.median(np.abs(rows - med))) * 1.4826, float(np.min(sig)))
        keep = np.abs(rows - med) <= 3 * mad
        rows, w = rows[keep], w[keep]
    row = float((rows * w).sum() / w.sum())
    return HorizonCue(row, float(1.0 / math.sqrt(w.sum())), len(rows), "objects")


class HorizonEstimator:
    """Smoothed horizon row over frames (pixels of the frame), with a confidence.

    Args:
        prior_row: the configured horizon row (the fallback).
        prior_sigma: its uncertainty, pixels; also the spread at which confidence is 0.
        rate_px_s: how fast the horizon may drift, pixels per sqrt(second) (random-walk noise).
        revert_s: time constant of the return to the configured horizon when no cue is seen, seconds.
    """

    def __init__(self, prior_row: float, prior_sigma: float, rate_px_s: float, revert_s: float = 10.0):
        self.prior_row = float(prior_row)
        self.revert_s = float(revert_s)
        self.prior_sigma = float(prior_sigma)
        self.rate = float(rate_px_s)
        self.reset()

    def reset(self) -> None:
        self.row = self.prior_row
        self.var = self.prior_sigma ** 2
        self._t: float | None = None
        self.sources: tuple[str, ...] = ("configured",)

    @property
    def sigma(self) -> float:
        return math.sqrt(self.var)

    @property
    def confidence(self) -> float:
        return float(np.clip(1.0 - self.sigma / self.prior_sigma, 0.0, 1.0))

    def update(self, timestamp: float, cues: Sequence[HorizonCue | None]) -> float:
        """Fold this frame's cues in; returns the smoothed row.

        Prediction: the row relaxes towards the configured one with time constant ``revert_s``
        (an Ornstein-Uhlenbeck process whose stationary spread is ``prior_sigma``), so with no cue the
        estimate returns to the configured horizon with zero confidence. Update: each cue is a Kalman
        measurement; one more than 4 sigma off is kept but down-weighted to that distance.
        """
        dt = 0.0 if self._t is None else max(0.0, float(timestamp) - self._t)
        self._t = float(timestamp)
        if dt > 0:
            a = math.exp(-dt / self.revert_s)
            self.row = self.prior_row + a * (self.row - self.prior_row)
            self.var = min(a * a * self.var + (1 - a * a) * self.prior_sigma ** 2 + self.rate ** 2 * dt,
                           self.prior_sigma ** 2)
        used = []
        for cue in cues:
            if cue is None or not math.isfinite(cue.row):
                continue
            r = cue.sigma ** 2
            innov = cue.row - self.row
            if innov ** 2 > 16.0 * (self.var + r):
                r = innov ** 2 / 16.0
            gain = self.var / (self.var + r)
            self.row += gain * innov
            self.var *= 1.0 - gain
            used.append(cue.source)
        self.sources = tuple(used) or ("configured",)
        return self.row
