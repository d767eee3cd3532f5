"""Ground drops (descending steps, kerbs, platform edges) from stereo and the fitted ground line.

Beyond a descending step the floor continues lower: those pixels lie *below* the ground line of
:mod:`clearway.stereo.obstacles`, i.e. their height above the ground (:func:`height_above_ground`) is
negative, by about the step's depth. The riser faces away from the camera, so the near floor ends
and the lowered floor starts on the same image row: the ground line's range at that row is the
distance of the edge. :func:`detect_drop` looks for such pixels in a walking corridor (central part
of the image width, below the horizon, nearer than a range) and reports the share and the edge.

Conventions: disparity in pixels (``d + doffs`` true), heights and distances in metres, rows top-down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Disparity
from .obstacles import GroundLine, height_above_ground


@dataclass(frozen=True)
class GroundDrop:
    """Result of :func:`detect_drop`.

    Attributes:
        hazard: the corridor shows a drop (``share >= min_share`` and at least ``min_pixels`` pixels).
        share: drop pixels / valid corridor pixels (0 when the corridor has no valid pixel).
        distance_m: distance of the edge (the lip of the step; ``None`` when there is no drop pixel).
        reason: short human text (what was measured).
        pixels: number of drop pixels.
        nearest_m: camera depth of the nearest drop pixel (the lowered floor itself; farther than the edge).
        depth_m: median height below the ground of the drop pixels (positive, metres).
        cue: ``"lower_ground"`` (the whole visible ground is lower than the floor), ``"below_ground"``
            (pixels below the ground line) or ``""`` (no drop pixel).
    """

    hazard: bool
    share: float
    distance_m: float | None
    reason: str
    pixels: int = 0
    nearest_m: float | None = None
    depth_m: float | None = None
    cue: str = ""

    def to_dict(self) -> dict[str, object]:
        def r(x: float | None, n: int = 3) -> float | None:
            return None if x is None else round(float(x), n)
        return {"hazard": self.hazard, "share": r(self.share, 4), "distance_m": r(self.distance_m),
                "pixels": self.pixels, "nearest_m": r(self.nearest_m), "depth_m": r(self.depth_m),
                "cue": self.cue, "reason": self.reason}


def _columns(width: int, width_fraction: float) -> tuple[int, int]:
    c0 = round(width * (1 - width_fraction) / 2)
    return c0, max(c0 + 1, round(width * (1 + width_fraction) / 2))


def corridor_mask(shape: tuple[int, int], ground: GroundLine, width_fraction: float = 0.4) -> np.ndarray:
    """``H x W`` bool: the central ``width_fraction`` of the columns, rows strictly below the horizon."""
    h, w = shape
    c0, c1 = _columns(w, width_fraction)
    r0 = int(np.clip(np.floor(ground.horizon_row) + 1, 0, h))
    mask = np.zeros((h, w), bool)
    mask[r0:, c0:c1] = True
    return mask


def detect_drop(disparity: Disparity, ground: GroundLine, min_drop_m: float = 0.15, min_share: float = 0.10,
                width_fraction: float = 0.4, max_range_m: float = 10.0, min_pixels: int = 50,
                edge_percentile: float = 95.0, floor_height_m: float | None = None,
                max_drop_m: float = 1.0, ground_height_m: float | None = None,
                margin_px: float = 0.25) -> GroundDrop:
    """Detect a ground drop ahead: valid corridor pixels more than ``min_drop_m`` below the ground line.

    Two cues, in this order:

    1. *The ground is lower than the walker's floor* (only with ``floor_height_m``, the camera height
       above the floor the walker stands on, remembered from earlier frames): when the fitted camera
       height exceeds it by more than ``min_drop_m`` (and at most ``max_drop_m``; more is a failed fit),
       the fit took the lower level: the pixels below the walker's floor line (same horizon) give
       the share and the lip as in cue 2; with none, ``distance_m`` is the range of the walker's
       floor at the bottom image row (the lip is out of view, nearer than that).
    2. *Pixels below the ground line*: corridor pixels whose height above ``ground`` is below
       ``-min_drop_m`` (with a disparity margin, see ``margin_px``); hazard when they are at least
       ``min_share`` of the valid corridor pixels, at least ``min_pixels``, and their median depth
       below the ground is at most ``max_drop_m`` (deeper means the line was fitted to something else
       than the floor: a wall, textured objects). ``distance_m`` is the median depth of the floor
       pixels on the 4 rows just below the nearest drop row (the lip); the ground line's range at
       that row when too few are valid.

    Args:
        disparity: the frame's disparity (left image).
        ground: the fitted (or geometric) ground line of this frame.
        min_drop_m: drop threshold (metres below the ground).
        min_share: share of the valid corridor pixels that must be drop pixels.
        width_fraction: the corridor is this central share of the image width, below the horizon ...
        max_range_m: ... and nearer than this (camera depth), where the height noise stays small.
        min_pixels: at least this many drop pixels (isolated mismatches are no drop).
        edge_percentile: the edge row is this percentile of the drop pixels' rows (robust "nearest row").
        floor_height_m: camera height above the walker's floor (``None`` = unknown: cue 2 only).
        max_drop_m: a drop deeper than this (either cue) is taken for a failed ground fit.
        margin_px: cue 2 counts a pixel only if it is below ``-min_drop_m`` even with its disparity
            ``margin_px`` larger (nearer, so higher): a floor pixel whose disparity is off by less
            than the margin is never a drop pixel, whatever its distance or the image scale.
        ground_height_m: camera height above the visible ground for cue 1 (default
            ``ground.camera_height_m``; the stage passes a median of the last frames' fits).
    """
    B, f = disparity.baseline_m, disparity.focal_px
    if floor_height_m is not None:
        seen = ground.camera_height_m if ground_height_m is None else ground_height_m
        lower = seen - floor_height_m
        if min_drop_m < lower <= max_drop_m:
            # the walker's floor: same horizon (parallel planes), the remembered height; the lip is
            # where the pixels below it end (cue 2 against that line), else below the bottom row
            floor = GroundLine(B / floor_height_m, ground.horizon_row, floor_height_m, 1.0, "floor")
            sub = detect_drop(disparity, floor, min_drop_m, 0.0, width_fraction, max_range_m, 1, edge_percentile,
                              max_drop_m=np.inf, margin_px=margin_px)
            h = disparity.values.shape[0]
            d_floor = floor.slope * (h - 1 - ground.horizon_row)
            bottom = float(f * B / d_floor) if d_floor > 0 else None
            distance = sub.distance_m if sub.distance_m is not None else bottom
            where = "edge unknown" if distance is None else f"edge at {distance:.1f} m"
            return GroundDrop(True, sub.share, distance, f"the ground ahead is {lower:.2f} m below the floor "
                              f"(camera {seen:.2f} m above it, {floor_height_m:.2f} m above "
                              f"the floor), {where}", sub.pixels, sub.nearest_m, float(lower), "lower_ground")
    c0, c1 = _columns(disparity.values.shape[1], width_fraction)  # heights depend on rows only: crop
    cols = slice(c0, c1)
    crop = Disparity(disparity.values[:, cols], disparity.valid[:, cols], f, B, disparity.doffs)
    hgt = height_above_ground(crop, ground)
    nearer = Disparity(crop.values + np.float32(margin_px), crop.valid, f, B, crop.doffs)
    hgt_safe = height_above_ground(nearer, ground) if margin_px else hgt
    z = crop.depth_m()
    with np.errstate(invalid="ignore"):
        corridor = corridor_mask(disparity.values.shape, ground, width_fraction)[:, cols] & crop.valid & \
            (z < max_range_m)
        drop = corridor & (hgt_safe < -min_drop_m)
    n_valid, n_drop = int(corridor.sum()), int(drop.sum())
    share = n_drop / n_valid if n_valid else 0.0
    if n_drop == 0:
        why = "no valid corridor pixel" if n_valid == 0 else f"no pixel {min_drop_m:g} m below the ground"
        return GroundDrop(False, share, None, why)
    rows, _ = np.nonzero(drop)
    edge_row = float(np.percentile(rows, edge_percentile))
    # the lip: the floor seen on the rows just below the nearest drop row (measured, not the line model)
    r0 = int(edge_row) + 1
    near_side = corridor[r0:r0 + 4] & ~drop[r0:r0 + 4]
    if near_side.sum() >= min(min_pixels, 10):
        distance = float(np.median(z[r0:r0 + 4][near_side]))
    else:
        d_ground = ground.slope * (edge_row - ground.horizon_row)
        distance = float(f * B / d_ground) if d_ground > 0 else None
    nearest = float(np.nanmin(z[drop]))
    depth = float(-np.median(hgt[drop]))
    enough = share >= min_share and n_drop >= min_pixels
    hazard = enough and depth <= max_drop_m
    where = f"edge at {distance:.1f} m" if distance is not None else "edge unknown"
    why = (f"{share:.0%} of the corridor ({n_drop} px) {depth:.2f} m below the ground, {where}"
           + ("" if enough else f" (below share {min_share:g} / {min_pixels} px)")
           + ("" if depth <= max_drop_m else f" (deeper than {max_drop_m:g} m: taken for a failed ground fit)"))
    return GroundDrop(hazard, float(share), distance, why, n_drop, nearest, depth, "below_ground")


class FloorMemory:
    """The camera height above the walker's floor: median of the last ``size`` accepted ground fits.

    A fit is accepted when no "lower ground" drop fired on it and, once the memory holds a value, its
    camera height is within ``max_drop_m`` of the remembered one (a fit metres off is a failed fit:
    a wall, a box, a washed-out frame). Stepping down is no problem: the camera is then again at its
    usual height above the new floor. ``reset()`` forgets (new clip, new mounting).
    """

    def __init__(self, size: int = 12, max_drop_m: float = 1.0, recent: int = 3):
        self.size, self.max_drop_m, self.recent = int(size), float(max_drop_m), int(recent)
        self._heights: list[float] = []
        self._recent: list[float] = []

    @property
    def height_m(self) -> float | None:
        return float(np.median(self._heights)) if self._heights else None

    def plausible(self, ground: GroundLine) -> bool:
        """Is this fit within ``max_drop_m`` of the remembered floor (always true while empty)?"""
        h = self.height_m
        return h is None or abs(ground.camera_height_m - h) <= self.max_drop_m

    @property
    def recent_height_m(self) -> float | None:
        """Median camera height of the last ``recent`` plausible fits (a one-frame fit error is no drop)."""
        return float(np.median(self._recent)) if self._recent else None

    def observe(self, ground: GroundLine) -> None:
        """Note a plausible fit of this frame (for :attr:`recent_height_m`)."""
        self._recent = [*self._recent, float(ground.camera_height_m)][-self.recent:]

    def update(self, ground: GroundLine) -> None:
        """Accept this fit as the walker's floor."""
        self._heights = [*self._heights, float(ground.camera_height_m)][-self.size:]

    def reset(self) -> None:
        self._heights, self._recent = [], []
