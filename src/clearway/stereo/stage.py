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
import logging

import numpy as np

from ..config import Config
from ..errors import CalibrationError, InputError
from ..pipeline import timer
from ..types import DepthMap, FrameResult, HazardWarning, WarningKind, WarningLevel
from .calibration import StereoCalibration, load_calibration, rectified_calibration
from .collision import CollisionMonitor
from .disparity import range_probe, range_saturation, require_valid
from .distance import box_disparity_spread, depth_sigma, object_distances
from .dropoff import FloorMemory, GroundDrop, detect_drop
from .learned import make_matcher
from .obstacles import fit_ground, ground_from_geometry, obstacle_map
from .rectify import Rectifier, check_rectified

log = logging.getLogger("clearway.stereo")
NEARNESS_SCALE_PX = 64.0  # stereo nearness = d / 64 px with an auto range (seed 004's default range)
RANGE_SATURATION_SHARE = 0.01  # more than 1 % of the matches at or beyond the range's top: a nearer scene


class DisparityStage:
    name = "stereo"

    def __init__(self, config: Config):
        self.config = config
        sc = config.stereo
        self.calibration: StereoCalibration | None = None
        self.rectifier: Rectifier | None = None
        if sc.calibration:
            self.calibration = load_calibration(sc.calibration, min_baseline_m=sc.min_baseline_m,
                                                max_baseline_m=sc.max_baseline_m)
        elif not (sc.focal_px and sc.baseline_m):
            raise CalibrationError("stereo needs the camera geometry: set stereo.calibration to a calibration file "
                                   "(run 'clearway calibrate'), or stereo.focal_px and stereo.baseline_m for a "
                                   "rectified pair")
        if not sc.rectified and (self.calibration is None or self.calibration.rectified):
            raise CalibrationError("stereo.rectified is false but no calibration with distortion/rotation is "
                                   "given to rectify with (stereo.calibration)")
        self._matcher = None
        self._size: tuple[int, int] | None = None
        self._checked = not sc.check_rectified
        self._range_warned = False
        self._frames = 0

    def geometry(self, width: int, height: int, native: tuple[int, int] | None = None) -> StereoCalibration:
        """The calibration for ``width x height`` frames captured at ``native`` (``None`` = not resized):
        a file without an image size takes the captured size, then every calibration is rescaled to
        the processed size (:meth:`StereoCalibration.rescaled`)."""
        sc = self.config.stereo
        native = tuple(native) if native else (width, height)
        if self.calibration is None:
            cal = rectified_calibration(float(sc.focal_px), float(sc.baseline_m), native,
                                        source="stereo.focal_px/baseline_m")
        else:
            if not self.calibration.size_known:  # fixed once, from the first frame as captured
                self.calibration = self.calibration.with_image_size(*native)
            cal = self.calibration
        return cal.rescaled(width, height)

    def _setup(self, frame) -> None:
        w, h = frame.width, frame.height
        cal = self.geometry(w, h, frame.raw_size)
        self.rectifier = None
        if not self.config.stereo.rectified and not cal.rectified:
            self.rectifier = Rectifier(cal)
            cal = self.rectifier.rectified_calibration
        self._matcher = make_matcher(cal.focal_px, cal.baseline_m, cal.doffs, self.config.stereo, cal.ndisp)
        self._size = (w, h)

    def __call__(self, result: FrameResult) -> None:
        frame = result.frame
        if frame.right is None:
            raise InputError("the stereo stage needs a right image: set source.stereo_layout to 'pair' or "
                             "'side_by_side'")
        if "stereo_down" in result.extras:
            return  # the right camera is unusable (clearway.health): no disparity, distances unknown
        if self._matcher is None or self._size != (frame.width, frame.height):
            self._setup(frame)
        left, right = frame.image, frame.right
        if self.rectifier is not None:
            with timer(result, "stereo.rectify"):
                left, right = self.rectifier(left, right)
        if not self._checked:
            with timer(result, "stereo.check"):
                check_rectified(left, right, self.config.stereo.max_row_offset_px)
            self._checked = True
        key = "stereo.sgbm" if self.config.stereo.method == "sgbm" else f"stereo.{self.config.stereo.method}"
        with timer(result, key):
            disp = self._matcher.compute(left, right, allow_empty=True)
        result.disparity = disp
        self._check_range(result, disp, left, right)
        require_valid(disp)

    def _check_range(self, result: FrameResult, disp, left, right) -> None:
        """Warn (once in the log, in ``extras`` on every frame checked) when the scene is nearer than the
        disparity range: valid disparities piling up at its top, or, on the first frame and every
        ``stereo.range_check_every``-th, a coarse pass with twice the range (:func:`range_probe`)
        finding more than 1 % of the matches beyond it."""
        sc = self.config.stereo
        nd = disp.num_disparities
        if not nd:
            return
        share = range_saturation(disp)
        if sc.range_check_every and self._frames % sc.range_check_every == 0:
            with timer(result, "stereo.range_probe"):
                share = max(share, range_probe(left, right, nd))
        self._frames += 1
        if share <= RANGE_SATURATION_SHARE:
            return
        near = disp.focal_px * disp.baseline_m / max(nd + disp.doffs, 1e-6)
        msg = (f"{100 * share:.1f} % of the scene lies beyond the {nd}-disparity range: parts of it are nearer "
               f"than {near:.2f} m and get no or wrong depth; raise stereo.num_disparities or lower "
               f"stereo.min_distance_m")
        result.extras["stereo_range_warning"] = msg
        if not self._range_warned:
            log.warning(msg)
            self._range_warned = True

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
                sigma_d = box_disparity_spread(disp, dets.xyxy, sc.box_shrink)
            dets.distance_m = dist
            dets.data["disparity_px"] = med.astype(np.float32)
            dets.data["valid_px"] = count
            dets.data["distance_sigma_m"] = depth_sigma(dist, sigma_d, disp.focal_px, disp.baseline_m).astype(
                np.float32)
        if result.depth is None:
            # nearness = d / the configured range; an auto range keeps the seed's 64 px scale, so the
            # nearness rules downstream do not change meaning with the calibration
            nd = float(sc.num_disparities if sc.num_disparities != "auto" else NEARNESS_SCALE_PX)
            nearness = np.clip(np.where(disp.valid, disp.values, 0.0) / nd, 0.0, 1.0)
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
            kind=WarningKind.GROUND_DROP, level=WarningLevel.CAUTION if far else WarningLevel.WARNING,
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
