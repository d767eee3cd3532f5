"""Horizontal zones and distance tiers of detected objects (seed 002 §3.5).

Conventions: ``cx`` is the box centre x divided by the frame width (0 = left
edge, 1 = right edge). Nearness is relative inverse depth in ``[0, 1]`` with
1 = nearest (``DepthMap.nearness``); metric distances are metres. Unknown
values are ``NaN`` and give the tier ``"unknown"``; nothing here raises on
missing or NaN depth. Unknown is never far: a box whose metric distance the depth map does
not know (``metric_m`` NaN there) has unknown nearness too, and the decision engine treats
unknown as near when it weighs risks.

Tiers (seed 002 §3.5; Stage 4 of the same seed states the inverse, "Near (< 0.33)",
which contradicts §3.5 and the 1 = near convention of §3.3, so §3.5 is used). The thresholds are
:class:`~clearway.config.ReasoningConfig` fields (their defaults are the seed's values and live there):

* nearness: Near ``n >= near``, Medium ``far <= n < near``, Far ``n < far``;
* metres:   Near ``d < near_m``, Medium ``near_m <= d < far_m``, Far ``d >= far_m``.

Zones (seed 002 §3.5): Left ``cx < zone_left``, Center ``zone_left <= cx <= zone_right``,
Right ``cx > zone_right``. When the geometry stage knows an object's ground footprint
(``detections.data["in_path"]`` 1/0), Center means *in the metric ego corridor* and Left/Right the
side of the footprint instead (:func:`metric_zones`); objects with unknown geometry keep the thirds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..types import DepthMap, Detections, Tier, Zone


def zone_columns(width: int, zone_left: float, zone_right: float) -> list[tuple[int, int]]:
    """Pixel column ranges ``[start, stop)`` of the Left / Center / Right zones of an image ``width`` wide,
    split at the fractions ``zone_left`` / ``zone_right``; each range holds at least one column."""
    a = max(round(zone_left * width), 1)
    b = max(round(zone_right * width), a + 1)
    return [(0, a), (a, b), (b, max(width, b + 1))]

LEFT, CENTER, RIGHT = Zone.LEFT, Zone.CENTER, Zone.RIGHT
NEAR, MEDIUM, FAR, UNKNOWN = Tier.NEAR, Tier.MEDIUM, Tier.FAR, Tier.UNKNOWN
ZONES = tuple(Zone)
TIERS = tuple(Tier)


def zone_of(cx_norm: np.ndarray | float, left: float, right: float) -> np.ndarray:
    """Zone names for normalised box-centre x positions (array in, array of str out)."""
    cx = np.asarray(cx_norm, dtype=np.float64)
    return np.where(cx < left, LEFT, np.where(cx > right, RIGHT, CENTER)).astype(object)


def tier_from_nearness(nearness: np.ndarray | float, near: float, far: float) -> np.ndarray:
    """Tier names for nearness values (1 = near); NaN -> ``"unknown"``."""
    n = np.asarray(nearness, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        out = np.where(n >= near, NEAR, np.where(n >= far, MEDIUM, FAR)).astype(object)
    out[~np.isfinite(n)] = UNKNOWN
    return out


def tier_from_metres(distance_m: np.ndarray | float, near_m: float, far_m: float) -> np.ndarray:
    """Tier names for metric distances; NaN, infinite or non-positive -> ``"unknown"``."""
    d = np.asarray(distance_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        out = np.where(d < near_m, NEAR, np.where(d < far_m, MEDIUM, FAR)).astype(object)
        out[~(np.isfinite(d) & (d > 0))] = UNKNOWN
    return out


def _centre_pixels(xyxy: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    cx = np.clip(((xyxy[:, 0] + xyxy[:, 2]) * 0.5).astype(np.int64), 0, w - 1)
    cy = np.clip(((xyxy[:, 1] + xyxy[:, 3]) * 0.5).astype(np.int64), 0, h - 1)
    return cy, cx


def sample_map(values: np.ndarray, xyxy: np.ndarray, mode: str = "center") -> np.ndarray:
    """Sample a dense ``H x W`` map (nearness or metres) for each box (pixels of that map).

    ``mode="center"``: the value at the box centre pixel (seed 002). ``mode="median"``: the
    median of the finite values in the central half of the box (robust to background pixels
    at the box edges and to holes). Boxes with no finite sample give ``NaN``.
    """
    xyxy = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    n = len(xyxy)
    if n == 0:
        return np.zeros(0, np.float32)
    values = np.asarray(values)
    h, w = values.shape
    if mode == "center":
        cy, cx = _centre_pixels(xyxy, (h, w))
        return values[cy, cx].astype(np.float32)
    out = np.full(n, np.nan, np.float32)
    for i, (x1, y1, x2, y2) in enumerate(xyxy):
        qx, qy = (x2 - x1) * 0.25, (y2 - y1) * 0.25
        c1, c2 = int(np.clip(x1 + qx, 0, w - 1)), int(np.clip(np.ceil(x2 - qx), 1, w))
        r1, r2 = int(np.clip(y1 + qy, 0, h - 1)), int(np.clip(np.ceil(y2 - qy), 1, h))
        patch = values[r1:max(r2, r1 + 1), c1:max(c2, c1 + 1)]
        patch = patch[np.isfinite(patch)]
        if patch.size:
            out[i] = np.median(patch)
    return out


def metric_zones(zone: np.ndarray, in_path: np.ndarray, x_left_m: np.ndarray | None,
                 x_right_m: np.ndarray | None) -> np.ndarray:
    """Zones from the metric ego corridor (``clearway.geometry``) where an object's geometry is known.

    ``in_path`` is 1 (footprint overlaps the corridor) -> Center; 0 -> Left or Right by the sign of the
    footprint centre ``(x_left_m + x_right_m) / 2`` (metres, right positive; the box centre's image
    side when the footprint is missing); -1 (unknown) keeps the image-third zone.
    """
    ip = np.asarray(in_path).astype(np.int64)
    out = np.asarray(zone, dtype=object).copy()
    out[ip == 1] = CENTER
    off = ip == 0
    if off.any():
        if x_left_m is not None and x_right_m is not None:
            mid = (np.asarray(x_left_m, np.float64) + np.asarray(x_right_m, np.float64)) * 0.5
        else:
            mid = np.full(len(ip), np.nan)
        image_side = np.where(out == LEFT, -1.0, 1.0)
        side = np.where(np.isfinite(mid), mid, image_side)
        out[off] = np.where(side[off] < 0, LEFT, RIGHT)
    return out


@dataclass
class SceneObjects:
    """Per-object spatial facts of one frame, as parallel arrays of length N.

    Attributes:
        zone: :class:`~clearway.types.Zone` values (``"left" | "center" | "right"``).
        tier: :class:`~clearway.types.Tier` values (``"near" | "medium" | "far" | "unknown"``).
        nearness: sampled nearness (1 = near), ``NaN`` when unknown.
        distance_m: metric distance in metres, ``NaN`` when unknown.
        class_name: class names (``"class_<id>"`` for unknown ids).
        confidence: detector scores in ``[0, 1]``.
        tier_source: ``"metric" | "nearness" | "none"`` per object.
    """

    zone: np.ndarray = field(default_factory=lambda: np.zeros(0, object))
    tier: np.ndarray = field(default_factory=lambda: np.zeros(0, object))
    nearness: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    distance_m: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    class_name: np.ndarray = field(default_factory=lambda: np.zeros(0, object))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    tier_source: np.ndarray = field(default_factory=lambda: np.zeros(0, object))

    def __len__(self) -> int:
        return len(self.zone)


def classify(detections: Detections | None, depth: DepthMap | None, frame_width: int, config=None,
             frame_height: int | None = None) -> SceneObjects:
    """Zones and tiers of every detection.

    The tier comes from, in order: ``detections.distance_m`` (stereo, metres), the
    depth map's ``metric_m`` sampled in the box, the depth map's nearness sampled in
    the box, else ``"unknown"``. ``config`` is a :class:`~clearway.config.ReasoningConfig`
    (defaults when ``None``). ``frame_width`` / ``frame_height`` are the size of the frame the boxes
    are in, pixels; a depth map of another size is sampled at the rescaled boxes.
    """
    if config is None:
        from ..config import ReasoningConfig

        config = ReasoningConfig()
    if detections is None or len(detections) == 0:
        return SceneObjects()
    xyxy = detections.xyxy
    n = len(xyxy)
    cx = (xyxy[:, 0] + xyxy[:, 2]) * (0.5 / max(int(frame_width), 1))
    zone = zone_of(cx, config.zone_left, config.zone_right)
    in_path = detections.data.get("in_path")
    if in_path is not None:
        zone = metric_zones(zone, in_path, detections.data.get("x_left_m"), detections.data.get("x_right_m"))

    dist = np.full(n, np.nan, np.float32)
    if detections.distance_m is not None:
        dist = detections.distance_m.astype(np.float32, copy=True)
    near = np.full(n, np.nan, np.float32)
    if depth is not None:
        sx = depth.shape[1] / max(int(frame_width), 1)
        sy = sx if frame_height is None else depth.shape[0] / max(int(frame_height), 1)
        boxes = xyxy if sx == sy == 1.0 else xyxy * np.array([sx, sy, sx, sy], np.float32)
        if depth.metric_m is not None and not np.isfinite(dist).all():
            missing = ~np.isfinite(dist)
            dist[missing] = sample_map(depth.metric_m, boxes[missing], config.tier_sample)
        near = sample_map(depth.nearness, boxes, config.tier_sample)
        if depth.metric_m is not None:
            # unknown stays unknown: where the metric channel has no distance (stereo holes, a dead
            # camera) the nearness there is a fill value, not a measurement (0 would read as "far")
            near[~np.isfinite(dist)] = np.nan

    metric_ok = np.isfinite(dist) & (dist > 0)
    tier = tier_from_nearness(near, config.near, config.far)
    if metric_ok.any():
        tier[metric_ok] = tier_from_metres(dist[metric_ok], config.near_m, config.far_m)
    source = np.where(metric_ok, "metric", np.where(np.isfinite(near), "nearness", "none")).astype(object)
    conf = np.nan_to_num(detections.confidence, nan=1.0)
    return SceneObjects(zone, tier, near, dist, detections.class_name, conf, source)
