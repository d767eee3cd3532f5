"""Appearance-based floor check: walls, doors and other unnamed obstacles without a model or depth
(the mcu tier; docs/guidance.md).

After Ulrich & Nourbakhsh, "Appearance-Based Obstacle Detection with Monocular Color Vision"
(AAAI 2000): the floor just ahead of the camera, a *reference patch* at the bottom of the image, is
taken as a sample of the floor; the image is smoothed (5 x 5 Gaussian, as the paper), converted to
HSV, and a pixel is an obstacle when its hue bin (hue only where saturation and value are high
enough for hue to mean something) **or** its intensity bin holds under ``rare`` of the reference's
pixels. The lowest obstacle pixel of each column (a run of ``run_px``, so one noisy pixel is not a
wall) gives the free-space height of that column (fraction of the image height, 0 = obstacle at the
bottom row, 1 = floor to the top).

The paper's robot looks down at the floor. A walker's chest-height camera does not: with a level
camera at ~1.3 m and ~40 degrees of vertical field of view, the bottom row sees the ground ~2.5-3.5 m
ahead, so **anything within the rubric's 2 m covers the reference patch itself** and the paper's
"lowest obstacle row" never sees it. Here the reference patch is therefore *tested* before it is used,
and a patch that fails is "not floor" - an obstacle filling the bottom of the view, or a floor model
that cannot be trusted; either way unknown, never safe:

* **vertical texture**: the share of gradient energy whose orientation is within 22.5 degrees of
  horizontal (edges within 22.5 degrees of vertical) exceeds ``max_vertical``. An isotropic texture
  gives 0.25; a floor seen obliquely is foreshortened vertically and gives less; walls, doors,
  fences, posts and poles (built along gravity, and vertical edges stay vertical in a level camera)
  give more. Default 0.5, twice the isotropic share. Patches with almost no texture (mean gradient
  under ``min_gradient`` = 1 grey level per pixel, about what sensor noise leaves after the 5 x 5
  blur) are not judged by this test.
* **floor above the horizon**: the patch's appearance continues above the horizon
  (``horizon_y``, fraction of the height from the top; 0.5 = a level camera) in at least half of the
  zone's columns (median free-space height above the horizon). A ground plane never reaches above
  the horizon; a wall that fills the view does.

Each of the zones Left / Center / Right (``zone_left`` / ``zone_right``, as
:mod:`clearway.reasoning.zones`) is tested with its own patch (rows ``rows``, the zone's columns).
The proposal (key ``"floor"``): Center floor -> none; Center not floor -> turn to a side whose patch
is floor (the one whose floor reaches higher), else STOP. Conventions: images BGR uint8 (or grey),
rows and columns as fractions, heights as fractions of the image height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..types import Action, Decision, ProposalKey, Severity
from .zones import zone_columns

ZONES = ("left", "center", "right")
_TAN_67_5 = math.tan(math.radians(67.5))  # |gx| > tan(67.5) |gy|: gradient within 22.5 deg of horizontal


@dataclass(frozen=True)
class ZoneFloor:
    """The reference-patch tests of one zone.

    Attributes:
        vertical: share of the patch's gradient energy from near-vertical edges (0-1; 0.25 isotropic).
        gradient: mean gradient in the patch, ``|d/dx| + |d/dy|`` in grey levels per pixel.
        free: median free-space height over the zone's columns (fraction of the image height).
        reason: ``""`` when the patch passes as floor, else why it does not.
    """

    vertical: float
    gradient: float
    free: float
    reason: str

    @property
    def floor(self) -> bool:
        return not self.reason


@dataclass(frozen=True)
class FloorCheck:
    """The floor check of one frame: one :class:`ZoneFloor` per zone, and the free-space height of
    every column (from its zone's floor model; fraction of the height; not serialised)."""

    left: ZoneFloor
    center: ZoneFloor
    right: ZoneFloor
    free_height: np.ndarray

    @property
    def blocked(self) -> bool:
        return not self.center.floor

    def to_dict(self) -> dict:
        out: dict = {"blocked": self.blocked}
        for name in ZONES:
            z = getattr(self, name)
            out[name] = {"floor": z.floor, "vertical": round(z.vertical, 3), "gradient": round(z.gradient, 1),
                         "free": round(z.free, 3), "reason": z.reason or None}
        return out

    def proposal(self) -> Decision | None:
        """STOP / TURN_LEFT / TURN_RIGHT at severity WARNING when the centre patch is not floor, else
        ``None``."""
        if not self.blocked:
            return None
        why = (f"floor: the centre reference patch is not floor ({self.center.reason})",
               f"left {'floor' if self.left.floor else self.left.reason}, "
               f"right {'floor' if self.right.floor else self.right.reason}")
        sides = [(z.free, a) for z, a in ((self.left, Action.TURN_LEFT), (self.right, Action.TURN_RIGHT)) if z.floor]
        if not sides:
            return Decision(Action.STOP, "Path blocked. Stop.", why, Severity.WARNING, ProposalKey.FLOOR.value)
        action = max(sides, key=lambda s: s[0])[1]
        msg = "Obstacle ahead. Turn left." if action is Action.TURN_LEFT else "Obstacle ahead. Turn right."
        return Decision(action, msg, why, Severity.WARNING, ProposalKey.FLOOR.value)


def _binned(hsv: np.ndarray, bins: int, min_saturation: int):
    """Per-pixel intensity bin, hue bin and "hue is meaningful" mask (``None`` for a grey image)."""
    if hsv.ndim == 2:
        return (hsv.astype(np.uint16) * bins >> 8).astype(np.uint8), None, None
    inten = (hsv[..., 2].astype(np.uint16) * bins >> 8).astype(np.uint8)
    hue = (hsv[..., 0].astype(np.uint16) * bins // 180).astype(np.uint8)
    hue_ok = (hsv[..., 1] >= min_saturation) & (hsv[..., 2] >= min_saturation)
    return inten, hue, hue_ok


def _rare(inten, hue, hue_ok, patch: np.ndarray, bins: int, rare: float) -> np.ndarray:
    n = int(patch.sum())
    if n == 0:
        return np.ones(patch.shape, bool)
    obst = (np.bincount(inten[patch], minlength=bins) < rare * n)[inten]
    if hue is not None:
        obst |= hue_ok & (np.bincount(hue[patch & hue_ok], minlength=bins) < rare * n)[hue]
    return obst


def obstacle_mask(hsv: np.ndarray, patch: np.ndarray, bins: int, rare: float, min_saturation: int) -> np.ndarray:
    """Ulrich & Nourbakhsh's classification: ``True`` where a pixel's hue or intensity bin holds under
    ``rare`` of the reference ``patch``'s pixels (hue shares are of all patch pixels).

    Args:
        hsv: ``H x W x 3`` OpenCV HSV (hue 0-179, saturation and value 0-255) or ``H x W`` intensity, uint8.
        patch: ``H x W`` boolean mask of the reference pixels (none: everything is an obstacle).
        bins: histogram bins per channel.
        rare: a bin holding under this share of the reference pixels is "not floor".
        min_saturation: hue counts only where saturation and value are at least this (0-255).
    """
    return _rare(*_binned(hsv, bins, min_saturation), patch, bins, rare)


def free_height(obstacles: np.ndarray, run_px: int = 3) -> np.ndarray:
    """``(W,)`` free-space height of each column: the rows below its lowest run of ``run_px`` obstacle
    pixels, as a fraction of the height (1 = no obstacle in the column)."""
    h = obstacles.shape[0]
    o = obstacles.astype(np.uint8)
    if run_px > 1:
        import cv2

        # o[y] stays set only when rows y-run_px+1 .. y are all obstacles (anchor at the kernel's bottom)
        o = cv2.erode(o, np.ones((run_px, 1), np.uint8), anchor=(0, run_px - 1), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0)
    rev = o[::-1]
    any_ = rev.any(axis=0)
    lowest_from_bottom = np.argmax(rev, axis=0)  # rows of floor below the lowest obstacle run
    return np.where(any_, lowest_from_bottom / h, 1.0).astype(np.float32)


def floor_check(image: np.ndarray, rows: tuple[float, float], horizon_y: float, max_vertical: float,
                min_gradient: float, bins: int, rare: float, min_saturation: int, *, zone_left: float,
                zone_right: float, run_px: int = 3) -> FloorCheck:
    """The floor check of one frame (see module doc). ``image``: ``H x W x 3`` BGR or ``H x W`` grey,
    uint8."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3) \
            or min(img.shape[:2]) < 8:
        from ..errors import InputError

        raise InputError(f"floor check needs an HxW(x3) uint8 image of at least 8x8, got {img.dtype} {img.shape}")
    blur = cv2.GaussianBlur(img, (5, 5), 0)
    grey = blur if blur.ndim == 2 else cv2.cvtColor(blur, cv2.COLOR_BGR2GRAY)
    hsv = blur if blur.ndim == 2 else cv2.cvtColor(blur, cv2.COLOR_BGR2HSV)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.abs(gx) + np.abs(gy)
    vert = np.abs(gx) > _TAN_67_5 * np.abs(gy)
    h, w = grey.shape
    r1 = min(int(rows[0] * h), h - 2)
    r2 = min(max(math.ceil(rows[1] * h), r1 + 2), h)
    inten, hue, hue_ok = _binned(hsv, bins, min_saturation)
    obst = np.empty((h, w), bool)
    cols = zone_columns(w, zone_left, zone_right)
    stats = []
    for a, b in cols:
        sl = np.s_[:, a:b]
        patch = np.zeros((h, b - a), bool)
        patch[r1:r2] = True
        obst[sl] = _rare(inten[sl], None if hue is None else hue[sl], None if hue_ok is None else hue_ok[sl],
                         patch, bins, rare)
        m = mag[r1:r2, a:b]
        energy = float(m.sum())
        vshare = float(m[vert[r1:r2, a:b]].sum() / energy) if energy > 0 else 0.0
        stats.append((vshare, float(m.mean()) / 8.0))  # Sobel 3x3 gain 8: grey levels per pixel (L1)
    free_all = free_height(obst, run_px)
    zones = []
    for (a, b), (vshare, grad) in zip(cols, stats):
        med = float(np.median(free_all[a:b]))
        reason = ""
        if grad >= min_gradient and vshare > max_vertical:
            reason = f"vertical texture: {vshare:.0%} of the edge energy from near-vertical edges > {max_vertical:.0%}"
        elif med > 1.0 - horizon_y:
            reason = (f"its appearance reaches above the horizon (median free height {med:.0%} of the image > "
                      f"{1.0 - horizon_y:.0%})")
        zones.append(ZoneFloor(vshare, grad, med, reason))
    return FloorCheck(zones[0], zones[1], zones[2], free_all)
