"""Synthetic stereo inputs for the stereo tests (random-dot pairs, rendered chessboards)."""

from __future__ import annotations

import cv2
import numpy as np


def texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    """A well-textured grey image (blurred noise), uint8 BGR."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w), dtype=np.uint8)
    img = cv2.GaussianBlur(img, (3, 3), 0.8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def shifted_pair(disparity: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A rectified pair whose true LEFT disparity is ``disparity`` (H x W, px): ``right[x - d] = left[x]``.

    Integer disparities are forward-warped exactly (nearer pixels win; right-image holes = pixels
    occluded in the left view get fresh texture); other maps use a backward warp (exact for constant d).
    """
    h, w = disparity.shape
    left = texture(h, w, seed)
    if np.allclose(disparity, np.round(disparity)):
        right = texture(h, w, seed + 1000)
        d = np.round(disparity).astype(np.int64)
        order = np.argsort(d, axis=None, kind="stable")  # far first, near overwrite
        ys, xs = np.unravel_index(order, d.shape)
        xr = xs - d[ys, xs]
        ok = xr >= 0
        right[ys[ok], xr[ok]] = left[ys[ok], xs[ok]]
        return left, right
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    right = cv2.remap(left, xs + disparity.astype(np.float32), ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return left, right


K_TRUE = np.array([[700.0, 0, 320], [0, 700.0, 240], [0, 0, 1]])
R_TRUE = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
T_TRUE = np.array([-0.12, 0.002, 0.001])
SIZE = (640, 480)


def chessboard_pairs(n: int = 12, pattern: tuple[int, int] = (9, 6), square_m: float = 0.03, seed: int = 1):
    """Render ``n`` chessboard pairs seen by the rig (K_TRUE, R_TRUE, T_TRUE), no distortion."""
    cols, rows = pattern
    sq = 40  # texture px per square
    m = sq  # white margin
    tw, th = (cols + 1) * sq + 2 * m, (rows + 1) * sq + 2 * m
    tex = np.full((th, tw), 255, np.uint8)
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 0:
                tex[m + r * sq: m + (r + 1) * sq, m + c * sq: m + (c + 1) * sq] = 0
    # texture px -> board metres (origin at the first inner corner)
    S = np.array([[square_m / sq, 0, -(m + sq) * square_m / sq], [0, square_m / sq, -(m + sq) * square_m / sq],
                  [0, 0, 1]])
    rng = np.random.default_rng(seed)
    lefts, rights = [], []
    for _ in range(n):
        rb = cv2.Rodrigues(rng.uniform(-0.35, 0.35, 3) * np.array([1, 1, 0.3]))[0]
        tb = np.array([rng.uniform(-0.12, 0.0), rng.uniform(-0.12, 0.0), rng.uniform(0.6, 0.9)])
        imgs = []
        for R, t in ((rb, tb), (R_TRUE @ rb, R_TRUE @ tb + T_TRUE)):
            H = K_TRUE @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
            img = cv2.warpPerspective(tex, H, SIZE, flags=cv2.INTER_LINEAR, borderValue=160)
            imgs.append(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
        lefts.append(imgs[0])
        rights.append(imgs[1])
    return lefts, rights
