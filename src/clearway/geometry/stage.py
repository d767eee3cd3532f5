"""The ``geometry`` mapping stage (runs after ``stereo_distance`` when ``camera.enabled``).

Per frame it fills, on ``result.detections`` (API kept stable for other stages):

* ``distance_m``: the combined forward distance ``Z`` of each object's near face, metres (``NaN`` =
  unknown); the stereo stage's own value, if any, moves to ``data["stereo_distance_m"]``;
* ``xyz_m`` / ``xyz_sigma_m``: ``(N, 3)`` ego-frame position of the box centre and its sigmas;
* ``data["distance_sigma_m"]``, ``data["distance_method"]`` (``ground``, ``size``, ``ground+size``,
  ``truncated``, ``fused``, ``none``), ``data["x_left_m"]`` / ``data["x_right_m"]`` (footprint),
  ``data["in_path"]`` (``int8``: 1 in the ego corridor, 0 not, -1 unknown), ``data["above_horizon"]``
  (bool: the box bottom is at or above the horizon, so the distance is unknown and, on a flat ground,
  the object's lowest point is above the camera) and, for tracked objects,
  ``data["ttc_s"]`` (scale-change TTC, seconds; ``NaN`` = unknown or not approaching);

and ``result.extras["geometry"]``: the camera model, horizon row / sigma / confidence / cues, and the
corridor. Sub-timings ``geometry.horizon`` and ``geometry.objects``.

Intrinsics: ``camera.calibration``, else ``stereo.calibration`` (the rig's left camera), else
``camera.focal_px`` / ``camera.hfov_deg``.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..pipeline import timer
from ..types import FrameResult
from .camera import CameraModel, camera_from_config
from .corridor import EgoCorridor
from .horizon import HorizonEstimator, horizon_from_lines, horizon_from_objects
from .position import object_geometry
from .ttc import ScaleTTC

REFERENCE_WIDTH = 640.0  # pixel sigmas in the config are for a frame this wide
HORIZON_RATE = 0.05  # horizon drift, fraction of the frame height per sqrt-second (head motion)


class GeometryStage:
    name = "geometry"

    def __init__(self, config: Config):
        if not config.camera.calibration and config.stereo.calibration and not config.camera.focal_px:
            # a stereo rig's left camera is the monocular camera too
            config = config.model_copy(update={"camera": config.camera.model_copy(
                update={"calibration": config.stereo.calibration})})
        self.config = config
        cam = config.camera
        # start-up check of the camera model (errors name the key); the frame size is known only later,
        # so without camera.image_size a 16:9 frame of source.target_width is checked
        size = cam.image_size
        if size is None and not cam.calibration:
            w = config.source.target_width or 640
            size = (w, round(w * 9 / 16))
        self._models: dict[tuple[int, int], CameraModel] = {}
        self.base = camera_from_config(cam, size)
        self.corridor = EgoCorridor.from_config(config.geometry, cam.lateral_offset_m)
        g = config.geometry
        self.ttc = ScaleTTC(g.ttc_window, g.ttc_min_samples, g.ttc_min_rate,
                            timeout_s=config.collision.track_timeout_s) if g.ttc else None
        self.horizon: HorizonEstimator | None = None
        self._facts: tuple[CameraModel, dict] | None = None

    def camera(self, width: int, height: int) -> CameraModel:
        key = (int(width), int(height))
        if key not in self._models:
            self._models[key] = camera_from_config(self.config.camera, key)
        return self._models[key]

    def __call__(self, result: FrameResult) -> None:
        cfg, g = self.config.camera, self.config.geometry
        frame = result.frame
        w, h = frame.width, frame.height
        k = w / REFERENCE_WIDTH
        model = self.camera(w, h)
        horizon_sigma = cfg.horizon_sigma_px * k
        dets = result.detections
        names = [] if dets is None else [dets.names.get(c, f"class_{c}") for c in dets.class_id.tolist()]
        facts: dict = {}
        if cfg.horizon == "auto":
            with timer(result, "geometry.horizon"):
                if self.horizon is None or self.horizon.prior_row != model.horizon_row:
                    prior_sigma = max(horizon_sigma, model.fy * math.tan(math.radians(cfg.pitch_sigma_deg)))
                    self.horizon = HorizonEstimator(model.horizon_row, prior_sigma, HORIZON_RATE * h)
                cues = []  # objects first: the lines cue is gated against what they say
                if dets is not None and len(dets):
                    xy = dets.xyxy
                    inside = (xy[:, 1] > 1) & (xy[:, 3] < h - 1)
                    cues.append(horizon_from_objects(xy, names, cfg.height_m, h, g.priors or None,
                                                     g.row_sigma_px * k, inside))
                cues.append(horizon_from_lines(frame.image, below_row=model.horizon_row - 0.1 * h))
                row = self.horizon.update(float(frame.timestamp), cues)
                row = float(np.clip(row, 1.0, h - 2.0))
                model = model.with_horizon(row)
                horizon_sigma = self.horizon.sigma
                facts["horizon_cues"] = [c.to_dict() for c in cues if c is not None]
                facts["horizon_confidence"] = round(self.horizon.confidence, 3)
        if self._facts is None or self._facts[0] is not model:
            static = {"camera": model.to_dict(), "horizon_row": round(model.horizon_row, 2),
                      "horizon_sigma_px": round(horizon_sigma, 2), "horizon_source": cfg.horizon,
                      "corridor": self.corridor.to_dict()}
            if model.notes:
                static["notes"] = list(model.notes)
            self._facts = (model, static)
        result.extras["geometry"] = {**self._facts[1], **facts}
        if dets is None or len(dets) == 0:
            if self.ttc is not None:
                self.ttc.update(None, np.zeros(0), float(frame.timestamp))
            return
        with timer(result, "geometry.objects"):
            extra = self._other_estimates(result, model)
            geo = object_geometry(model, dets.xyxy, names, horizon_sigma_px=horizon_sigma,
                                  row_sigma_px=g.row_sigma_px * k, height_sigma_m=g.height_sigma_m,
                                  size_prior=g.size_prior, priors=g.priors or None, extra=extra)
            if dets.distance_m is not None and "stereo_distance_m" not in dets.data and result.disparity is not None:
                dets.data["stereo_distance_m"] = dets.distance_m.astype(np.float32)
            dets.distance_m = geo.distance_m.astype(np.float32)
            dets.xyz_m = geo.xyz_m.astype(np.float32)
            dets.xyz_sigma_m = geo.xyz_sigma_m.astype(np.float32)
            dets.data["distance_sigma_m"] = geo.sigma_m.astype(np.float32)
            dets.data["distance_method"] = geo.method
            dets.data["x_left_m"] = geo.x_left_m.astype(np.float32)
            dets.data["x_right_m"] = geo.x_right_m.astype(np.float32)
            dets.data["in_path"] = self.corridor.in_path(geo.x_left_m, geo.x_right_m, geo.distance_m)
            # bottom at or above the horizon: no ground distance; on a flat ground the object's lowest
            # point is then above the camera (a sign, a branch at head height, a traffic light)
            dets.data["above_horizon"] = dets.xyxy[:, 3] <= model.horizon_row
            if self.ttc is not None:
                ttc = self.ttc.update(dets.track_id, dets.xyxy[:, 3] - dets.xyxy[:, 1], float(frame.timestamp),
                                      usable=~geo.truncated)
                dets.data["ttc_s"] = np.where(np.isfinite(ttc), ttc, np.nan).astype(np.float32)

    def _other_estimates(self, result: FrameResult, model: CameraModel) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(Z, sigma)`` of stereo (``Z^2 sigma_d / (f B)``) and of the depth model's metres, if present.

        The depth model is used only when its metres agree with the ground plane where both see the
        ground (:func:`depth_ground_scale` within ``1 + geometry.depth_rel_sigma`` either way), or when
        no ground is visible to check; a model trained indoors is off by 3-10x on a road (docs/depth.md).
        """
        g = self.config.geometry
        dets = result.detections
        out = []
        disp = result.disparity
        stereo = dets.data.get("stereo_distance_m", dets.distance_m if disp is not None else None)
        if stereo is not None and disp is not None:
            z = np.asarray(stereo, np.float64)
            sig = dets.data.get("stereo_sigma_m")
            if sig is None:
                sig = z ** 2 * g.stereo_disparity_sigma_px / (disp.focal_px * disp.baseline_m)
            out.append((z, np.asarray(sig, np.float64)))
        depth = result.depth
        if g.use_depth_model and depth is not None and depth.metric_m is not None and depth.source != "stereo":
            from ..reasoning.zones import sample_map

            sx = depth.shape[1] / result.frame.width
            sy = depth.shape[0] / result.frame.height
            scale = depth_ground_scale(model, depth.metric_m, dets.xyxy)
            result.extras.setdefault("geometry", {})["depth_ground_scale"] = \
                None if scale is None else round(scale, 3)
            if scale is None or abs(math.log(scale)) <= math.log1p(g.depth_rel_sigma):
                boxes = dets.xyxy * np.array([sx, sy, sx, sy], np.float32)
                z = sample_map(depth.metric_m, boxes, "median").astype(np.float64)
                out.append((z, z * g.depth_rel_sigma))
        return out

    def reset(self) -> None:
        if self.horizon is not None:
            self.horizon.reset()
        if self.ttc is not None:
            self.ttc.reset()


def depth_ground_scale(camera: CameraModel, metric_m: np.ndarray, xyxy: np.ndarray, min_samples: int = 12
                       ) -> float | None:
    """Median of ``ground distance / depth-model distance`` over ground pixels (``None`` if too few).

    Samples a 12 x 9 lattice over the lower part of the frame below the horizon (from a quarter of the
    way between horizon and bottom), columns 30-70 % of the width, outside every detection box; the
    geometric ground distance of each sample's row against the depth map's metres there.
    """
    from .ground import ground_distance

    w, h = camera.width, camera.height
    top = camera.horizon_row + 0.25 * (h - camera.horizon_row)
    if not top < h - 2:
        return None
    rows = np.linspace(top, h - 2, 12)
    cols = np.linspace(0.3 * w, 0.7 * w, 9)
    uu, vv = np.meshgrid(cols, rows)
    free = np.ones(uu.shape, bool)
    for x1, y1, x2, y2 in np.asarray(xyxy, np.float64).reshape(-1, 4):
        free &= ~((uu >= x1) & (uu <= x2) & (vv >= y1) & (vv <= y2))
    if free.sum() < min_samples:
        return None
    mh, mw = metric_m.shape
    d = metric_m[np.clip((vv[free] * mh / h).astype(int), 0, mh - 1), np.clip((uu[free] * mw / w).astype(int), 0,
                                                                                   mw - 1)]
    g = ground_distance(camera, vv[free])
    ok = np.isfinite(d) & (d > 0) & np.isfinite(g)
    if ok.sum() < min_samples:
        return None
    return float(np.median(g[ok] / d[ok]))


def build(config: Config) -> GeometryStage | None:
    """The geometry stage when ``camera.enabled``; a bad camera model raises :class:`ConfigError`."""
    if not config.camera.enabled:
        return None
    try:
        return GeometryStage(config)
    except ConfigError:
        raise
    except (ValueError, OSError) as exc:
        raise ConfigError(f"camera: {exc}") from exc


__all__ = ["GeometryStage", "build"]
