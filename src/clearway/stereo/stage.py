"""Pipeline stages of the stereo concept: disparity (perception), distance (mapping), collision (reasoning).

* ``stereo`` (``build_disparity``): needs ``frame.right``; rectifies when ``stereo.calibration`` is
  given and ``stereo.rectified`` is false; checks on the first frame that the pair is rectified;
  fills ``result.disparity``. Sub-timings ``stereo.rectify``, ``stereo.check``, ``stereo.sgbm``.
* ``stereo_distance`` (``build_distance``): ``detections.distance_m`` (median disparity in the shrunken
  box; ``NaN`` = unknown) plus ``data["disparity_px"]``/``data["valid_px"]``; when nothing else did,
  ``result.depth`` (source ``"stereo"``) and ``result.obstacle_map`` (above-ground pixels nearer than
  ``grid.max_range_m`` or ``stereo.obstacle_range_m``); ground line in ``extras["stereo_ground"]``;
  with ``stereo.drop_detection`` a ``HazardWarning(kind="ground_drop")`` in ``result.warnings`` when
  :func:`clearway.stereo.dropoff.detect_drop` fires on a v-disparity ground fit (``extras["stereo_drop"]``),
  held for ``stereo.drop_hold_s`` over frames that saw none.
* ``collision`` (``build_collision``): ``result.warnings`` of kind ``"collision"``. Ego speed is
  ``extras["ego_speed_mps"]`` when a source provides it, else ``collision.speed_mps``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import Config
from ..errors import CalibrationError, InputError
from ..pipeline import timer
from ..types import DepthMap, FrameResult, HazardWarning, WarningLevel
from .calibration import StereoCalibration, load_calibration, rectified_calibration
from .collision import CollisionMonitor
from .disparity import StereoMatcher, require_valid
from .distance import object_distances
from .dropoff import FloorMemory, GroundDrop, detect_drop
from .obstacles import fit_ground, ground_from_geometry, obstacle_map
from .rectify import Rectifier, check_rectified


class DisparityStage:
    name = "stereo"

    def __init__(self, config: Config):
        self.config = config
        sc = config.stereo
        self.calibration: StereoCalibration | None = None
        self.rectifier: Rectifier | None = None
        if sc.calibration:
            self.calibration = load_calibration(sc.calibration)
            if not sc.rectified and not self.calibration.rectified:
                self.rectifier = Rectifier(self.calibration)
        elif not (sc.focal_px and sc.baseline_m):
            raise CalibrationError("stereo needs the camera geometry: set stereo.calibration to a calibration file "
                                   "(run 'clearway calibrate'), or stereo.focal_px and stereo.baseline_m for a "
                                   "rectified pair")
        if not sc.rectified and self.rectifier is None and (self.calibration is None or
                                                            not self.calibration.rectified):
            raise CalibrationError("stereo.rectified is false but no calibration with distortion/rotation is "
                                   "given to rectify with (stereo.calibration)")
        self._matcher: StereoMatcher | None = None
        self._checked = not sc.check_rectified

    def _geometry(self, width: int, height: int) -> StereoCalibration:
        sc = self.config.stereo
        if self.calibration is None:
            return rectified_calibration(float(sc.focal_px), float(sc.baseline_m), (width, height),
                                         source="stereo.focal_px/baseline_m")
        cal = self.rectifier.rectified_calibration if self.rectifier is not None else self.calibration
        cw, ch = cal.image_size
        if cal.size_known and (cw, ch) != (width, height):
            sx, sy = width / cw, height / ch
            if abs(sx - sy) > 0.01 * sx or self.rectifier is not None:
                cal.check_frame(width, height)  # raises: aspect changed, or maps need the calibrated size
            cal = cal.scaled(sx, sy)
        return cal

    def __call__(self, result: FrameResult) -> None:
        frame = result.frame
        if frame.right is None:
            raise InputError("the stereo stage needs a right image: set source.stereo_layout to 'pair' or "
                             "'side_by_side'")
        if "stereo_down" in result.extras:
            return  # the right camera is unusable (clearway.health): no disparity, distances unknown
        left, right = frame.image, frame.right
        if self.rectifier is not None:
            with timer(result, "stereo.rectify"):
                left, right = self.rectifier(left, right)
        if not self._checked:
            with timer(result, "stereo.check"):
                check_rectified(left, right, self.config.stereo.max_row_offset_px)
            self._checked = True
        if self._matcher is None:
            cal = self._geometry(left.shape[1], left.shape[0])
            self._matcher = StereoMatcher(cal.focal_px, cal.baseline_m, cal.doffs, self.config.stereo)
        with timer(result, "stereo.sgbm"):
            disp = self._matcher.compute(left, right, allow_empty=True)
        result.disparity = disp
        require_valid(disp)

    def reset(self) -> None:
        self._checked = not self.config.stereo.check_rectified


class DistanceStage:
    name = "stereo_distance"

    def __init__(self, config: Config):
        self.config = config
        self.floor = FloorMemory(max_drop_m=config.stereo.drop_max_m)
        self._last: tuple[float, GroundDrop] | None = None  # (timestamp, drop) of the last hazard

    def __call__(self, result: FrameResult) -> None:
        disp = result.disparity
        if disp is None:
            return
        sc = self.config.stereo
        dets = result.detections
        if dets is not None and len(dets):
            with timer(result, "stereo_distance.objects"):
                dist, med, count = object_distances(dets, disp, sc.box_shrink, sc.min_valid_px, return_stats=True)
            dets.distance_m = dist
            dets.data["disparity_px"] = med.astype(np.float32)
            dets.data["valid_px"] = count
        if result.depth is None:
            nearness = np.clip(np.where(disp.valid, disp.values, 0.0) / float(sc.num_disparities), 0.0, 1.0)
            result.depth = DepthMap(nearness=nearness, metric_m=disp.depth_m(), source="stereo")
        need_map = sc.obstacles and result.obstacle_map is None
        ground = None
        if need_map or sc.drop_detection:
            with timer(result, "stereo_distance.ground"):
                if sc.ground == "vdisparity":
                    ground = fit_ground(disp)
                if ground is None and sc.ground != "none" and sc.camera_height_m:
                    # level camera, principal row assumed at the image centre
                    ground = ground_from_geometry(disp, sc.camera_height_m, (disp.values.shape[0] - 1) / 2)
            result.extras["stereo_ground"] = None if ground is None else ground.to_dict()
        if need_map:
            with timer(result, "stereo_distance.obstacles"):
                rng = self.config.grid.max_range_m or sc.obstacle_range_m
                result.obstacle_map = obstacle_map(disp, rng, ground, sc.obstacle_min_height_m,
                                                   sc.obstacle_max_height_m)
        if sc.drop_detection:
            self._warn_drop(result, disp, ground)
        result.extras["stereo_coverage"] = round(disp.coverage, 4)

    def _warn_drop(self, result: FrameResult, disp, ground) -> None:
        """Drop check on a v-disparity fit (a geometric ground says nothing about this frame's floor)."""
        sc = self.config.stereo
        drop = None
        if ground is not None and ground.method == "vdisparity":
            with timer(result, "stereo_distance.drop"):
                drop = self._drop(disp, ground)
        if drop is not None:
            result.extras["stereo_drop"] = drop.to_dict()
        now = float(result.frame.timestamp)
        if drop is not None and drop.hazard:
            self._last = (now, drop)
        elif self._last is not None and 0 <= now - self._last[0] <= sc.drop_hold_s:
            # a drop seen a moment ago does not vanish with one washed-out, shaken or failed frame
            drop = dataclasses.replace(self._last[1], reason=f"held: {self._last[1].reason}")
        if drop is None or not drop.hazard:
            return
        far = drop.distance_m is not None and drop.distance_m > sc.drop_caution_m
        where = "" if drop.distance_m is None else f" at {drop.distance_m:.1f} m"
        result.warnings.append(HazardWarning(
            kind="ground_drop", level=WarningLevel.CAUTION if far else WarningLevel.WARNING,
            message=f"drop ahead{where}: {drop.reason}", distance_m=drop.distance_m))

    def _drop(self, disp, ground) -> GroundDrop | None:
        """Both drop cues against the remembered floor; ``None`` when the fit is implausible (failed)."""
        sc, floor = self.config.stereo, self.floor
        if not floor.plausible(ground):
            return None
        floor.observe(ground)
        drop = detect_drop(disp, ground, sc.drop_min_m, sc.drop_share, sc.drop_corridor_width, sc.drop_range_m,
                           floor_height_m=floor.height_m or sc.camera_height_m, max_drop_m=sc.drop_max_m,
                           ground_height_m=floor.recent_height_m, margin_px=sc.drop_margin_px)
        if not (drop.hazard and drop.cue == "lower_ground"):
            floor.update(ground)
        return drop

    def reset(self) -> None:
        self.floor.reset()
        self._last = None


class CollisionStage:
    name = "collision"

    def __init__(self, config: Config):
        self.monitor = CollisionMonitor(config.collision)

    def __call__(self, result: FrameResult) -> None:
        speed = result.extras.get("ego_speed_mps")
        warnings = self.monitor.update(result.detections, float(result.frame.timestamp),
                                       None if speed is None else float(speed))
        result.warnings.extend(warnings)

    def reset(self) -> None:
        self.monitor.reset()


def build_disparity(config: Config) -> DisparityStage | None:
    return DisparityStage(config) if config.stereo.enabled else None


def build_distance(config: Config) -> DistanceStage | None:
    return DistanceStage(config) if config.stereo.enabled else None


def build_collision(config: Config) -> CollisionStage | None:
    return CollisionStage(config) if config.collision.enabled else None
