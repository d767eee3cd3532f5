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
* the rule of :mod:`.combine` merges what exists, in two tiers: ground contact and size prior first
  (they share the horizon, which is itself estimated from object sizes, so they are not independent
  votes), then that monocular estimate as **one** sensor beside stereo and the depth model. So two
  monocular cues never outvote stereo; a two-sensor conflict resolves to the nearer.

Outputs (``ObjectGeometry``) are in the level ego frame: ``xyz_m[:, 0]`` X right, ``[:, 1]`` Y down
(camera at 0, ground at ``+height_m``), ``[:, 2]`` Z forward, of the point of the box centre at the
object's distance (DepthAI's spatial-detection convention); ``Z`` is the distance to the object's
near face (where it touches the ground), which is what a collision check needs. ``x_left_m`` /
``x_right_m`` bound its footprint: on the side facing the image centre a box also shows the
object's flank, so that edge is limited to ``outer edge -/+ class width`` when a width prior exists.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..config import GeometryConfig, field_default
from .camera import CameraModel
from .combine import CONFLICT_SIGMAS, combine_one
from .ground import MIN_DENOM
from .priors import HEIGHT_PRIORS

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
                    horizon_sigma_px: float = 0.0, row_sigma_px: float = field_default(GeometryConfig, "row_sigma_px"),
                    height_sigma_m: float = field_default(GeometryConfig, "height_sigma_m"),
                    size_prior: bool = field_default(GeometryConfig, "size_prior"),
                    priors: Mapping[str, tuple[float, float]] | None = None,
                    extra: Sequence[tuple[np.ndarray, np.ndarray]] = (), border_px: float = 1.0) -> ObjectGeometry:
    """Distances, positions and footprints of boxes ``xyxy`` (pixels of ``camera``'s image).

    ``row_sigma_px`` and ``horizon_sigma_px`` are in pixels of this image; ``extra`` are further
    ``(Z, sigma)`` estimates (metres) combined with the monocular ones. The maths is that of
    :func:`.ground.ground_distance_sigma`, :func:`.priors.size_distance` and :func:`.combine.combine`,
    written as one scalar loop (a frame has 1-50 objects, where numpy's per-call cost dominates).
    """
    boxes = np.asarray(xyxy, np.float64).reshape(-1, 4).tolist()
    n = len(boxes)
    table = HEIGHT_PRIORS if not priors else {**HEIGHT_PRIORS, **{k.lower(): (float(v[0]), float(v[1]))
                                                                   for k, v in priors.items()}}
    ex = [(np.asarray(ze, np.float64).tolist(), np.asarray(se, np.float64).tolist()) for ze, se in extra]
    fx, fy, cx, cy, hc = camera.fx, camera.fy, camera.cx, camera.cy, camera.height_m
    sp, cp = math.sin(camera.pitch_rad), math.cos(camera.pitch_rad)
    sv2 = row_sigma_px ** 2 + horizon_sigma_px ** 2
    rel_h = height_sigma_m / hc
    sq2r = math.sqrt(2.0) * row_sigma_px
    w_img, h_img = camera.width, camera.height
    lo_edge, hi_edge = border_px - 1.0 + 1e-9, border_px
    nan = math.nan
    rows: list[tuple] = []
    methods: list[str] = []
    truncs: list[bool] = []
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        name = str(class_names[i]).lower()
        cut_b, cut_t = y2 >= h_img - hi_edge, y1 <= lo_edge
        trunc = cut_b or cut_t or x1 <= lo_edge or x2 >= w_img - hi_edge
        b = (y2 - cy) / fy
        down, fwd = b * cp + sp, cp - b * sp
        if down > MIN_DENOM and fwd > 0:
            zg = hc * fwd / down
            if cut_b:  # contact below the frame: the bottom row's ground is an upper bound
                sg = zg
            else:
                dz = hc / (fy * down * down)
                sg = math.sqrt(dz * dz * sv2 + (zg * rel_h) ** 2)
        else:
            zg = sg = nan
        zs = ss = nan
        hpx = y2 - y1
        prior = table.get(name) if size_prior and not (cut_t or cut_b) and hpx > 0.5 else None
        if prior is not None:
            zs = fy * prior[0] / hpx
            ss = zs * math.hypot(prior[1] / prior[0], sq2r / hpx)
        g_ok, s_ok = zg == zg, zs == zs
        # tier 1: the two monocular cues (written out: see combine_one)
        if g_ok and s_ok:
            if abs(zg - zs) <= CONFLICT_SIGMAS * math.sqrt(sg * sg + ss * ss):
                wg, ws = 1.0 / (sg * sg), 1.0 / (ss * ss)
                z, sig = (wg * zg + ws * zs) / (wg + ws), 1.0 / math.sqrt(wg + ws)
            else:
                z, sig = (zg, sg) if zg <= zs else (zs, ss)
                sig = max(sig, abs(zg - zs) / 2.0)
        elif g_ok:
            z, sig = zg, sg
        else:
            z, sig = zs, ss
        # tier 2: the monocular estimate is one sensor beside stereo / the depth model
        e_ok = False
        if ex:
            zlist, slist = [z], [sig]
            for ze, se in ex:
                zlist.append(ze[i])
                slist.append(se[i])
                e_ok = e_ok or (ze[i] == ze[i] and se[i] == se[i])
            z, sig, _ = combine_one(zlist, slist)
        if z != z:
            method = "none"
        elif e_ok:
            method = "fused"
        elif cut_b and g_ok and not s_ok:
            method = "truncated"
        else:
            method = "ground+size" if g_ok and s_ok else ("ground" if g_ok else "size")
        # rays through the box centre and the bottom corners, scaled to forward distance z
        ac, bc = ((x1 + x2) * 0.5 - cx) / fx, ((y1 + y2) * 0.5 - cy) / fy
        fwdc = cp - bc * sp
        if fwdc > 1e-9 and fwd > 1e-9 and z == z:
            X, Y = z * ac / fwdc, z * (bc * cp + sp) / fwdc
            xl, xr = z * (x1 - cx) / fx / fwd, z * (x2 - cx) / fx / fwd
            wp = WIDTH_PRIORS.get(name)
            if wp is not None:
                if x1 > cx:  # wholly right of the centre: the left edge may be the flank
                    xl = max(xl, xr - wp)
                elif x2 < cx:
                    xr = min(xr, xl + wp)
            rel = sig / z
            sx, sy = abs(X) * rel, abs(Y) * rel
        else:
            X = Y = xl = xr = sx = sy = nan
        rows.append((X, Y, z, sx, sy, sig, xl, xr, zg, sg, zs, ss))
        methods.append(method)
        truncs.append(trunc)
    a = np.array(rows, np.float64).reshape(n, 12)
    return ObjectGeometry(a[:, 2], a[:, 5], a[:, 0:3], a[:, 3:6], a[:, 6], a[:, 7], a[:, 8], a[:, 9], a[:, 10],
                          a[:, 11], np.array(methods, object), np.array(truncs, bool))
