"""Per-object metric geometry: distance with sigma, 3D position, ground footprint.

Inputs are boxes ``x1 y1 x2 y2`` in pixels of the frame the :class:`CameraModel` describes. For
every object:

* **ground contact**: the box bottom ``y2`` is where the object stands; :func:`ground_distance_sigma`.
  A box cut by the bottom border stands below the frame: the ground distance of the bottom row is
  an upper bound and is used with a sigma as large as itself (``method`` ``"truncated"``); a bottom at
  or above the horizon gives no ground distance (``NaN``);
* **size prior**: ``Z = fy * H_class / h_px`` for classes with a prior (:mod:`.priors`), unless the
  box is cut by the top or bottom border;
* **other sensors**: optional ``(Z, sigma)`` arrays (stereo, depth model) passed in ``extra``;
* :func:`.combine.combine` merges what exists by inverse variance.

Outputs (``ObjectGeometry``) are in the level ego frame: ``xyz_m[:, 0]`` X right, ``[:, 1]`` Y down
(camera at 0, ground at ``+height_m``), ``[:, 2]`` Z forward, of the point of the box centre at the
object's distance (DepthAI's spatial-detection convention); ``Z`` is the distance to the object's
near face (where it touches the ground), which is what a collision check needs. ``x_left_m`` /
``x_right_m`` bound its footprint: on the side facing the image centre a box also shows the
object's flank, so that edge is limited to ``outer edge -/+ class width`` when a width prior exists.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel
from .combine import combine
from .ground import ground_distance_sigma
from .priors import priors_for, size_distance

WIDTH_PRIORS: dict[str, float] = {
    "person": 0.5, "pedestrian": 0.5, "cyclist": 0.6, "bicycle": 0.6, "motorcycle": 0.8, "car": 1.8,
    "van": 2.0, "truck": 2.5, "bus": 2.55,
}
"""class name -> typical width in metres (shoulders; EU vehicle widths incl. mirrors folded: car
1.75-1.85, van 2.0, truck/bus limit 2.55 m); bounds the flank side of a footprint."""

METHODS = ("none", "ground", "size", "ground+size", "truncated", "fused")


@dataclass
class ObjectGeometry:
    """Per-object results, parallel arrays of length N (metres; ``NaN`` = unknown)."""

    distance_m: np.ndarray  # combined forward distance Z of the near face
    sigma_m: np.ndarray  # its 1-sigma uncertainty
    xyz_m: np.ndarray  # (N, 3) ego-frame X, Y, Z of the box centre at distance Z
    xyz_sigma_m: np.ndarray  # (N, 3) sigmas of X, Y, Z
    x_left_m: np.ndarray  # footprint lateral bounds at distance Z
    x_right_m: np.ndarray
    ground_m: np.ndarray  # ground-contact estimate and sigma
    ground_sigma_m: np.ndarray
    size_m: np.ndarray  # size-prior estimate and sigma
    size_sigma_m: np.ndarray
    method: np.ndarray  # (N,) object: which estimates were used
    truncated: np.ndarray  # (N,) bool: the box touches a frame border

    def __len__(self) -> int:
        return len(self.distance_m)


def object_geometry(camera: CameraModel, xyxy: np.ndarray, class_names: Sequence[str], *,
                    horizon_sigma_px: float = 0.0, row_sigma_px: float = 1.5, height_sigma_m: float = 0.05,
                    size_prior: bool = True, priors: Mapping[str, tuple[float, float]] | None = None,
                    extra: Sequence[tuple[np.ndarray, np.ndarray]] = (), border_px: float = 1.0) -> ObjectGeometry:
    """Distances, positions and footprints of boxes ``xyxy`` (pixels of ``camera``'s image).

    ``row_sigma_px`` and ``horizon_sigma_px`` are in pixels of this image; ``extra`` are further
    ``(Z, sigma)`` estimates (metres) combined with the monocular ones.
    """
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    n = len(xyxy)
    x1, y1, x2, y2 = xyxy.T
    w, h = camera.width, camera.height
    cut_bottom = y2 >= h - border_px
    cut_top = y1 <= border_px - 1.0 + 1e-9
    truncated = cut_bottom | cut_top | (x1 <= border_px - 1.0 + 1e-9) | (x2 >= w - border_px)

    zg, sg = ground_distance_sigma(camera, y2, row_sigma_px, horizon_sigma_px, height_sigma_m)
    # bottom cut by the frame: the contact is below the image, nearer than the bottom row's ground
    sg = np.where(cut_bottom, zg, sg)
    names = [str(c).lower() for c in class_names]
    if size_prior and n:
        hp, hs = priors_for(names, priors)
        zs, ss = size_distance(camera, y2 - y1, hp, hs, row_sigma_px)
        bad = cut_top | cut_bottom
        zs = np.where(bad, np.nan, zs)
        ss = np.where(bad, np.nan, ss)
    else:
        zs = ss = np.full(n, np.nan)
    z, sigma, _ = combine([(zg, sg), (zs, ss), *extra])

    g_ok, s_ok = np.isfinite(zg), np.isfinite(zs)
    e_ok = np.zeros(n, bool)
    for ze, se in extra:
        e_ok |= np.isfinite(ze) & np.isfinite(se)
    method = np.full(n, "none", dtype=object)
    method[g_ok] = "ground"
    method[s_ok & ~g_ok] = "size"
    method[g_ok & s_ok] = "ground+size"
    method[cut_bottom & g_ok & ~s_ok] = "truncated"
    method[e_ok] = "fused"
    method[~np.isfinite(z)] = "none"

    # rays through the box centre and the bottom corners, scaled to forward distance z
    a_c, b_c, c_c = camera.rays((x1 + x2) * 0.5, (y1 + y2) * 0.5)
    a_l, _, c_l = camera.rays(x1, y2)
    a_r, _, c_r = camera.rays(x2, y2)
    with np.errstate(invalid="ignore", divide="ignore"):
        X = z * a_c / c_c
        Y = z * b_c / c_c
        xl = z * a_l / c_l
        xr = z * a_r / c_r
        rel = sigma / z
    width = np.array([WIDTH_PRIORS.get(nm, np.nan) for nm in names], np.float64) if n else np.zeros(0)
    has_w = np.isfinite(width)
    # box wholly right of the centre: its left edge may be the flank; limit it to outer edge - width
    right_side = has_w & (a_l > 0)
    left_side = has_w & (a_r < 0)
    xl = np.where(right_side, np.maximum(xl, xr - width), xl)
    xr = np.where(left_side, np.minimum(xr, xl + width), xr)
    xyz = np.stack([X, Y, z], axis=1) if n else np.zeros((0, 3))
    xyz_sigma = np.stack([np.abs(X) * rel, np.abs(Y) * rel, sigma], axis=1) if n else np.zeros((0, 3))
    return ObjectGeometry(z, sigma, xyz, xyz_sigma, xl, xr, zg, sg, zs, ss, method, truncated)
