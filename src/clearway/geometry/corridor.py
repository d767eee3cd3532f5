"""The ego corridor in metres and the "in path" test.

The corridor is the band of the ground the ego will sweep going straight ahead, in the ego frame of
:mod:`clearway.geometry.camera` (``X`` right of the camera, ``Z`` forward):
``|X - centre| <= half_width`` for ``0 < Z <= range_m``, with ``centre = -lateral_offset_m`` (the camera
sits ``lateral_offset_m`` right of the path's centre line).

Half-widths: walker ``body_width/2 + margin`` (0.25 + 0.25 = 0.5 m), vehicle the lane half-width
(1.8 m, a 3.6 m motorway lane), robot ``width/2 + margin``. An object is **in path** when its ground
footprint ``[x_left, x_right]`` at its distance overlaps the corridor; ``in_path`` is ``1``/``0``, and
``-1`` when the object's geometry is unknown (then the image-third zones stay the rule).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import CameraConfig, field_default

IN_PATH, OUT_OF_PATH, UNKNOWN = 1, 0, -1


@dataclass(frozen=True)
class EgoCorridor:
    """A straight corridor: ``half_width_m`` each side of ``centre_m``, up to ``range_m`` ahead."""

    half_width_m: float
    centre_m: float = 0.0
    range_m: float = 60.0
    kind: str = "custom"

    @classmethod
    def from_config(cls, geometry_cfg,
                    lateral_offset_m: float = field_default(CameraConfig, "lateral_offset_m")) -> EgoCorridor:
        g = geometry_cfg
        half = {"walker": g.body_width_m / 2 + g.body_margin_m, "vehicle": g.lane_half_width_m,
                "robot": g.robot_width_m / 2 + g.robot_margin_m}[g.corridor]
        return cls(float(half), -float(lateral_offset_m), float(g.corridor_range_m), g.corridor)

    @property
    def bounds(self) -> tuple[float, float]:
        return self.centre_m - self.half_width_m, self.centre_m + self.half_width_m

    def in_path(self, x_left: np.ndarray, x_right: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``int8`` per object: 1 footprint overlaps the corridor, 0 it does not, -1 unknown (NaN inputs)."""
        lo, hi = self.bounds
        xl, xr, z = (np.asarray(t, np.float64) for t in (x_left, x_right, z))
        known = np.isfinite(xl) & np.isfinite(xr) & np.isfinite(z)
        with np.errstate(invalid="ignore"):
            hit = (xr >= lo) & (xl <= hi) & (z > 0) & (z <= self.range_m)
        return np.where(known, np.where(hit, IN_PATH, OUT_OF_PATH), UNKNOWN).astype(np.int8)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "half_width_m": self.half_width_m, "centre_m": self.centre_m,
                "range_m": self.range_m}
