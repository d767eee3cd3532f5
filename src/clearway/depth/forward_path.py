"""The forward-path decision on the fused obstacle map (seed 003 §3.0.6, eq. 3.6-3.8).

::

    R_nav = {(x, y) : 0.3 W <= x <= 0.7 W, 0.6 H <= y <= H}     (eq. 3.6)
    rho   = sum_{R_nav} L(x, y) / |R_nav|                       (eq. 3.7)
    SAFE_FORWARD     if rho <  tau_nav and sigma_avg <  tau_conf
    CAUTION_FORWARD  if rho <  tau_nav and sigma_avg >= tau_conf   (eq. 3.8)
    STOP_TURN        if rho >= tau_nav

with the seed's ``tau_nav = 0.4`` and ``tau_conf = 0.35`` (config ``fusion.tau_nav``, ``fusion.tau_conf``).
``x`` and ``y`` are integer pixel indices (column, row; row 0 at the top), so for ``W = 10`` the region
holds columns 3..7.
``sigma_avg`` is the mean depth uncertainty over the same region ``R_nav`` (the seed does
not say over which pixels; the region the decision is about is used). Labels map to
:class:`~clearway.types.Action` FORWARD / CAUTION / STOP with rule ``"forward_path"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..types import Action, Decision, ProposalKey, Severity

SAFE_FORWARD = "SAFE_FORWARD"
CAUTION_FORWARD = "CAUTION_FORWARD"
STOP_TURN = "STOP_TURN"

_ACTIONS = {
    SAFE_FORWARD: (Action.FORWARD, Severity.INFO, "Path ahead is clear."),
    CAUTION_FORWARD: (Action.CAUTION, Severity.ADVISORY, "Go slowly, the path ahead is uncertain."),
    STOP_TURN: (Action.STOP, Severity.WARNING, "Stop. Obstacle ahead, turn."),
}


@dataclass(frozen=True)
class ForwardPath:
    """Outcome of eq. 3.6-3.8: the seed's ``label``, ``rho``, ``sigma_avg`` and the :class:`Decision`."""

    label: str
    rho: float
    sigma_avg: float
    decision: Decision

    def to_dict(self) -> dict[str, object]:
        return {"label": self.label, "rho": round(self.rho, 4), "sigma_avg": round(self.sigma_avg, 4)}


def nav_region(shape_hw: tuple[int, int], x_range: tuple[float, float] = (0.3, 0.7),
               y_range: tuple[float, float] = (0.6, 1.0)) -> tuple[slice, slice]:
    """``(rows, cols)`` slices of R_nav: pixel indices with ``x0*W <= x <= x1*W`` and ``y0*H <= y <= y1*H``."""
    h, w = shape_hw
    c0, c1 = math.ceil(x_range[0] * w - 1e-9), min(w - 1, math.floor(x_range[1] * w + 1e-9))
    r0, r1 = math.ceil(y_range[0] * h - 1e-9), min(h - 1, math.floor(y_range[1] * h + 1e-9))
    if c1 < c0 or r1 < r0:
        raise InputError(f"the navigation region is empty for a {w}x{h} map")
    return slice(r0, r1 + 1), slice(c0, c1 + 1)


def obstacle_density(obstacle_map: np.ndarray, region: tuple[slice, slice] | None = None) -> float:
    """``rho`` of eq. 3.7: the mean of ``L`` over R_nav."""
    L = np.asarray(obstacle_map, np.float32)
    if L.ndim != 2 or L.size == 0:
        raise InputError(f"obstacle map must be a non-empty HxW array, got shape {L.shape}")
    rows, cols = region or nav_region(L.shape)
    vals = L[rows, cols]
    if not np.isfinite(vals).all():
        raise InputError("obstacle map has NaN or infinite values in the navigation region")
    return float(vals.mean())


def classify(rho: float, sigma_avg: float, tau_nav: float, tau_conf: float) -> str:
    """Eq. 3.8 as a label."""
    if not (math.isfinite(rho) and math.isfinite(sigma_avg)):
        return STOP_TURN  # no usable measure: the conservative branch
    if rho >= tau_nav:
        return STOP_TURN
    return SAFE_FORWARD if sigma_avg < tau_conf else CAUTION_FORWARD


def decide_forward(obstacle_map: np.ndarray, sigma: np.ndarray | None = None, *, tau_nav: float,
                   tau_conf: float) -> ForwardPath:
    """Eq. 3.6-3.8 on an ``H x W`` obstacle map ``L`` and its depth uncertainty ``sigma`` (None = 0)."""
    L = np.asarray(obstacle_map, np.float32)
    region = nav_region(L.shape) if L.ndim == 2 else None
    rho = obstacle_density(L, region)
    if sigma is None:
        sigma_avg = 0.0
    else:
        s = np.asarray(sigma, np.float32)
        if s.shape != L.shape:
            raise InputError(f"sigma has shape {s.shape}, obstacle map {L.shape}")
        sigma_avg = float(np.mean(s[region]))
    label = classify(rho, sigma_avg, tau_nav, tau_conf)
    action, severity, message = _ACTIONS[label]
    reasons = (f"{label}: rho={rho:.3f} ({'>=' if rho >= tau_nav else '<'} tau_nav {tau_nav}), "
               f"sigma_avg={sigma_avg:.3f} ({'>=' if sigma_avg >= tau_conf else '<'} tau_conf {tau_conf})",)
    rule = ProposalKey.FORWARD_PATH.value
    return ForwardPath(label, rho, sigma_avg, Decision(action, message, reasons, severity, rule))
