"""Uncertainty-guided fusion of depth and detections into an obstacle map (seed 003 §3.0.5, Alg. 3).

Alg. 3, as implemented by :func:`fuse`::

    R_high  = sigma_D < tau_u                      (eq. 3.5, tau_u = 0.3)
    L_depth = clip(nearness, d_min, d_max)         (d_min = 0.4, d_max = 0.8)
    L_det   = RasterizeDetections(B)               (1 inside a (dilated) box, else 0)
    L       = R_high * L_depth + (1 - R_high) * L_det
    L       = GaussianBlur(L, 5 x 5)

**Depth convention.** The seed writes ``L_depth = 1 - D_norm``. That is an obstacle
likelihood that grows with nearness when ``D_norm`` is normalised *depth* (grows with
distance). Here the input is already ``nearness`` (normalised inverse depth, 1 = near,
see :mod:`clearway.depth.normalise`), so ``L_depth = nearness`` — the same quantity as the
seed's ``1 - D_norm``. Feeding MiDaS' raw normalised inverse depth through ``1 - D_norm``
would mark far pixels as obstacles; that reading is not used.

**Clip bounds.** With the seed's literal clip, a confident pixel has ``L >= d_min = 0.4``,
which equals ``tau_nav``: a forward region seen entirely with confident depth always
gives ``rho >= 0.4`` (STOP_TURN). ``clip_mode="rescale"`` maps ``[d_min, d_max]`` linearly
onto ``[0, 1]`` instead (below ``d_min`` = free, above ``d_max`` = obstacle); it is an
option, not the default.

Optional half-resolution processing (the seed's "50% resolution + bilinear upsampling")
computes and smooths ``L`` at half size and upsamples bilinearly to the frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class FusionResult:
    """The fused map and its parts, all ``H x W`` at frame resolution.

    Attributes:
        obstacle_map: ``L`` in ``[0, 1]``, float32 (1 = obstacle).
        confident: ``R_high`` (bool), where depth was trusted.
    """

    obstacle_map: np.ndarray
    confident: np.ndarray


def dilate_boxes(xyxy: np.ndarray, alpha: float, shape_hw: tuple[int, int] | None = None) -> np.ndarray:
    """Grow each box by ``alpha`` of its size (each side moves out by ``alpha/2`` of the width/height).

    This is seed 003's ``DilateBox(b, alpha)`` (``alpha = 0.1``); boxes are clipped to the frame
    when ``shape_hw`` is given.
    """
    b = np.asarray(xyxy, np.float32).reshape(-1, 4).copy()
    if alpha < 0:
        raise InputError(f"dilation must be >= 0, got {alpha}")
    if alpha and len(b):
        dw = (b[:, 2] - b[:, 0]) * alpha / 2
        dh = (b[:, 3] - b[:, 1]) * alpha / 2
        b += np.stack([-dw, -dh, dw, dh], axis=1)
    if shape_hw is not None:
        h, w = shape_hw
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, w)
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0, h)
    return b


def rasterize_detections(xyxy: np.ndarray, shape_hw: tuple[int, int], *, dilate: float,
                         confidence: np.ndarray | None = None) -> np.ndarray:
    """``L_det``: an ``H x W`` float32 map, 1 inside any box (or its confidence, if given), 0 outside.

    A pixel ``(x, y)`` (integer index) is inside box ``x1, y1, x2, y2`` when
    ``floor(x1) <= x < ceil(x2)`` and ``floor(y1) <= y < ceil(y2)``. Overlaps take the maximum.
    """
    h, w = shape_hw
    out = np.zeros((h, w), np.float32)
    boxes = dilate_boxes(xyxy, dilate, shape_hw)
    conf = np.ones(len(boxes), np.float32) if confidence is None else np.asarray(confidence, np.float32).reshape(-1)
    if len(conf) != len(boxes):
        raise InputError(f"{len(conf)} confidences for {len(boxes)} boxes")
    for (x1, y1, x2, y2), c in zip(boxes, conf):
        c0, r0 = int(np.floor(x1)), int(np.floor(y1))
        c1, r1 = int(np.ceil(x2)), int(np.ceil(y2))
        if c1 > c0 and r1 > r0:
            region = out[r0:r1, c0:c1]
            np.maximum(region, c, out=region)
    return out


def depth_likelihood(nearness: np.ndarray, clip: tuple[float, float],
                     mode: Literal["clip", "rescale"]) -> np.ndarray:
    """``L_depth`` from nearness (1 = near): clipped to ``[d_min, d_max]`` (seed), or rescaled to [0, 1]."""
    lo, hi = clip
    if not 0.0 <= lo < hi <= 1.0:
        raise InputError(f"fusion clip bounds must satisfy 0 <= low < high <= 1, got {clip}")
    n = np.asarray(nearness, np.float32)
    if mode == "clip":
        return np.clip(n, lo, hi)
    if mode == "rescale":
        return np.clip((n - lo) / (hi - lo), 0.0, 1.0)
    raise InputError(f"unknown clip mode '{mode}' (expected 'clip' or 'rescale')")


def fuse(nearness: np.ndarray, sigma: np.ndarray | None, det_map: np.ndarray, *, tau_u: float,
         clip: tuple[float, float], clip_mode: Literal["clip", "rescale"], blur: int,
         half_resolution: bool) -> FusionResult:
    """Seed 003 Alg. 3 on frame-sized maps (see the module notes for the conventions).

    Args:
        nearness: ``H x W`` in [0, 1], 1 = near.
        sigma: ``H x W`` depth uncertainty in nearness units (``None`` = all zero: all confident).
        det_map: ``H x W`` ``L_det`` from :func:`rasterize_detections`.
        tau_u: confidence threshold of eq. 3.5 (strict ``sigma < tau_u`` is confident).
        blur: odd Gaussian kernel size (1 = no smoothing); OpenCV derives sigma from it.
        half_resolution: fuse and blur at half size, bilinear upsampling back.
    """
    import cv2

    n = np.asarray(nearness, np.float32)
    if n.ndim != 2:
        raise InputError(f"nearness must be HxW, got shape {n.shape}")
    s = np.zeros_like(n) if sigma is None else np.asarray(sigma, np.float32)
    d = np.asarray(det_map, np.float32)
    if s.shape != n.shape or d.shape != n.shape:
        raise InputError(f"fusion inputs differ in shape: nearness {n.shape}, sigma {s.shape}, detections {d.shape}")
    if not (np.isfinite(n).all() and np.isfinite(d).all()):
        raise InputError("fusion inputs contain NaN or infinite values")
    if blur < 1 or blur % 2 == 0:
        raise InputError(f"fusion blur kernel must be odd and >= 1, got {blur}")
    s = np.where(np.isfinite(s), s, np.inf)  # unknown sigma -> not confident
    h, w = n.shape
    if half_resolution:
        hh, hw = max(1, h // 2), max(1, w // 2)
        n = cv2.resize(n, (hw, hh), interpolation=cv2.INTER_AREA)
        d = cv2.resize(d, (hw, hh), interpolation=cv2.INTER_AREA)
        s = cv2.resize(np.minimum(s, 1e6), (hw, hh), interpolation=cv2.INTER_AREA)
    confident = s < tau_u
    fused = np.where(confident, depth_likelihood(n, clip, clip_mode), d).astype(np.float32)
    if blur > 1:
        fused = cv2.GaussianBlur(fused, (blur, blur), 0, borderType=cv2.BORDER_REPLICATE)
    if half_resolution:
        fused = cv2.resize(fused, (w, h), interpolation=cv2.INTER_LINEAR)
        confident = cv2.resize(confident.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
    return FusionResult(np.clip(fused, 0.0, 1.0), confident)
