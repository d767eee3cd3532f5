"""One validated configuration for the whole pipeline.

A config is built from, in increasing priority: the defaults below, a preset
(``desktop``, ``pi``, ``mcu``, ``glasses``, ``vehicle``, ``vehicle-quality``; TOML files shipped in
``clearway/presets``), a user TOML or YAML file, and ``section.key=value``
overrides (the CLI's ``--set``). Unknown keys and wrong types raise
:class:`~clearway.errors.ConfigError` naming the key, e.g. ``grid.rows``.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESETS = ("desktop", "pi", "mcu", "glasses", "vehicle", "vehicle-quality")


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class SourceConfig(_Section):
    """How frames are read (see ``clearway.io.sources``)."""

    target_width: int | None = Field(640, ge=16, le=8192, description="resize to this width (bicubic, keeps aspect)")
    skip: int = Field(1, ge=1, description="process every n-th frame")
    grayscale: bool = False
    stereo_layout: Literal["none", "pair", "side_by_side"] = "none"
    reopen: bool = Field(True, description="reopen a live source that fails, with backoff")
    reopen_max_backoff_s: float = Field(5.0, gt=0)
    prefetch: int = Field(4, ge=0, le=64, description="file sources: frames decoded ahead on a reader thread")
    max_pixels: int = Field(
        40_000_000, ge=1, le=1 << 30,
        description="refuse images/videos larger than this many pixels, read from the file header before decoding")

    @field_validator("target_width", mode="before")
    @classmethod
    def _no_resize(cls, value: Any) -> Any:
        """``none``/``off``/``0`` (e.g. ``--set source.target_width=none``) keep the frame size."""
        if value == 0 or (isinstance(value, str) and value.strip().lower() in ("", "none", "null", "off")):
            return None
        return value


class DetectorConfig(_Section):
    """Object detector (see ``clearway.detect``)."""

    enabled: bool = False
    model: str | None = Field(None, description="registry name or path to .onnx/.tflite/.pt")
    family: Literal["auto", "yolo", "ssd", "fomo", "fastestdet", "yolox", "ultralytics"] = "auto"
    labels: str | None = Field(None, description="label file; default from the registry or model metadata")
    conf: float = Field(0.25, ge=0, le=1)
    iou: float = Field(0.45, ge=0, le=1)
    max_det: int = Field(300, ge=1, le=10000)
    classes: list[str] | None = Field(None, description="allow-list of class names; None = all")
    class_map: dict[str, str] = Field(default_factory=dict, description="rename classes, e.g. {truck = 'car'}")
    dilate: float = Field(0.0, ge=0, le=1, description="grow boxes by this fraction (seed 003 alpha = 0.1)")
    grayscale: bool = False
    input_size: int | None = Field(None, ge=32, le=4096)
    threads: int | None = Field(None, ge=1, le=256)
    providers: list[str] = Field(default_factory=lambda: ["CPUExecutionProvider"])
    delegate: str | None = Field(None, description="path of a LiteRT external delegate .so")
    delegate_options: dict[str, str] = Field(default_factory=dict)
    track: bool = Field(False, description="ByteTrack multi-object tracking, fills detections.track_id")
    track_buffer: int = Field(30, ge=1, description="frames a lost track is kept")
    track_activation: float = Field(0.25, ge=0, le=1, description="minimum confidence that starts a track")
    track_match: float = Field(0.8, gt=0, le=1, description="track/detection matching threshold")
    frame_rate: float = Field(30.0, gt=0, description="source frame rate for the tracker")


class DepthConfig(_Section):
    """Monocular depth (see ``clearway.depth``)."""

    enabled: bool = False
    model: str | None = Field(None, description="registry name or path to a .onnx/.tflite depth model")
    spec: Literal["auto", "fastdepth", "midas_small", "depth_anything_v2_small"] = Field(
        "auto", description="model family (input size, colours, normalisation, output); auto = from file name/shape")
    normalise: Literal["minmax", "percentile"] = "minmax"
    percentile: tuple[float, float] = (2.0, 98.0)
    passes: int = Field(1, ge=1, le=5, description="stochastic passes for uncertainty (seed 003 N = 1-5)")
    uncertainty: Literal["auto", "mc_dropout", "tta"] = "auto"
    dropout_ratio: float | None = Field(None, ge=0, lt=1, description="MC-dropout rate; None = the model's own")
    threads: int | None = Field(None, ge=1, le=256)


class StereoConfig(_Section):
    """Stereo disparity and metric distance (see ``clearway.stereo``, docs/stereo.md).

    Defaults (measured against plain SGBM in docs/stereo.md): SGBM 3-way on grey images, P1/P2 = 8/32 * channels
    * block_size^2, speckle window 0.06 % of the image, SGBM's internal + an explicit left-right check,
    disparity range from the calibration or from ``min_distance_m``.
    """

    enabled: bool = False
    method: Literal["sgbm", "hitnet", "anynet"] = Field(
        "sgbm", description="disparity backend: OpenCV SGBM, or a learned network through ONNX Runtime")
    model: str | None = Field(None, description="learned backend: ONNX file (None = the shared model for the method)")
    learned_validity: Literal["photometric", "lr", "none"] = Field(
        "photometric", description="learned backend validity: photometric check (cheap), left-right check "
        "(second inference on the mirrored pair) or none (only out-of-frame pixels are invalid)")
    learned_max_photo_error: float = Field(
        0.1, gt=0, le=1, description="photometric check: max 5x5 mean |I_left - I_right(x - d)|, share of the grey "
        "range (occluded and mismatched pixels fail)")
    learned_max_side: int | None = Field(
        None, ge=64, description="hitnet: downscale so the longer side is at most this (None = native size)")
    calibration: str | None = Field(None, description="calibration file (OpenCV YAML/JSON, KITTI, Middlebury)")
    focal_px: float | None = Field(None, gt=0, description="rectified focal length if no calibration file, px "
                                   "(at the captured frame size)")
    baseline_m: float | None = Field(None, gt=0, description="stereo baseline if no calibration file, metres")
    min_baseline_m: float = Field(0.01, gt=0, description="a calibration with a shorter baseline is refused")
    max_baseline_m: float = Field(2.0, gt=0, description="a calibration with a longer baseline is refused")
    rectified: bool = Field(True, description="frames are already rectified; False = rectify with the calibration")
    check_rectified: bool = Field(True, description="on the first frame, reject a pair whose rows disagree")
    max_row_offset_px: float = Field(2.0, gt=0, description="median |dy| of matches above this = not rectified")
    mode: Literal["sgbm", "3way", "hh", "hh4"] = "3way"
    min_disparity: int = 0
    num_disparities: int | Literal["auto"] = Field(
        "auto", description="SGBM range (multiple of 16) or auto = the calibration's ndisp, else "
        "f*B/min_distance_m - doffs, rounded up to 16")
    min_distance_m: float = Field(0.5, gt=0, description="nearest distance of interest, metres (auto range; 0.5 m: "
                                  "arm's length for a walker, a robot's bumper)")
    max_auto_disparities: int = Field(256, ge=16, multiple_of=16, description="cap of the auto range")
    block_size: int = Field(5, ge=1, le=51)
    p1: int | None = Field(None, description="default 8*channels*block_size^2")
    p2: int | None = Field(None, description="default 32*channels*block_size^2")
    uniqueness_ratio: int = Field(15, ge=0, description="best cost must beat the second best by this % "
                                  "(15: the 'fewer wrong depths' end of OpenCV's usual 5-15)")
    speckle_window_size: int | Literal["auto"] = Field(
        "auto", description="speckle filter: regions smaller than this are removed (px); auto = 0.06 % of the image")
    speckle_range: int = Field(2, ge=0, description="max disparity step inside a speckle region, px")
    disp12_max_diff: int = 1
    pre_filter_cap: int = 63
    grayscale: bool = Field(True, description="match on grey images (P1/P2 defaults then use 1 channel)")
    downscale: float = Field(1.0, gt=0, le=1, description="match at this scale, rescale the disparity")
    pad_left: bool = Field(True, description="pad the pair on the left by the range so the left strip is matched "
                           "too (else its first num_disparities columns are invalid)")
    lr_check: bool = Field(True, description="left-right consistency check (second SGBM pass, mirrored)")
    lr_max_diff: float = Field(1.0, gt=0, description="max |d_left - d_right| in px for the left-right check")
    lr_scale: float = Field(0.5, gt=0, le=1, description="the right-view pass of the left-right check runs at this "
                            "scale (0.5: about 1/8 of a full pass; tolerance at least 1/scale px)")
    range_check_every: int = Field(30, ge=0, description="every n-th frame (and the first) a coarse pass with twice "
                                   "the range checks that the scene is not nearer than the range (0 = never)")
    wls: bool = Field(False, description="WLS filtering (cv2.ximgproc) with its confidence map")
    wls_lambda: float = Field(8000.0, gt=0)
    wls_sigma: float = Field(1.5, gt=0)
    wls_min_confidence: float = Field(0.5, ge=0, le=1, description="WLS pixels below this confidence are invalid")
    median_filter: int = Field(0, ge=0, le=5, description="median filter of the valid disparities (0 = off, 3, 5)")

    @field_validator("num_disparities")
    @classmethod
    def _nd16(cls, v):
        if v != "auto" and (int(v) < 16 or int(v) % 16 or int(v) > 1024):
            raise ValueError("num_disparities must be 'auto' or a multiple of 16 from 16 to 1024")
        return v

    box_shrink: float = Field(0.5, gt=0, le=1, description="per-object distance from the central part of the box")
    min_valid_px: int = Field(20, ge=1, description="fewer valid disparities in the box = unknown distance")
    obstacles: bool = Field(True, description="compute the stereo obstacle map (pixels above the ground)")
    ground: Literal["vdisparity", "geometry", "none"] = Field(
        "vdisparity", description="ground removal: v-disparity fit (falls back to geometry), camera geometry, none")
    camera_height_m: float | None = Field(None, gt=0, description="camera height above a flat ground, metres")
    obstacle_min_height_m: float = Field(0.2, ge=0, description="lower points count as ground")
    obstacle_max_height_m: float = Field(2.5, gt=0, description="higher points (overhead) are ignored")
    obstacle_range_m: float = Field(20.0, gt=0, description="used when grid.max_range_m is not set")
    drop_detection: bool = Field(True, description="warn of ground drops (descending steps) below the fitted ground")
    drop_min_m: float = Field(0.15, gt=0, description="a pixel this far below the ground is a drop (a stair riser)")
    drop_share: float = Field(0.10, gt=0, le=1, description="share of the valid corridor pixels that flags a drop")
    drop_corridor_width: float = Field(0.4, gt=0, le=1, description="walking corridor: central share of the width")
    drop_range_m: float = Field(10.0, gt=0, description="corridor pixels nearer than this are checked, metres")
    drop_margin_px: float = Field(0.25, ge=0, description="a drop pixel stays below drop_min_m with its disparity "
                                  "this much larger (robust to matching noise at any distance)")
    drop_max_m: float = Field(1.0, gt=0, description="ground fits more than this off the remembered floor are failed")
    drop_hold_s: float = Field(0.5, ge=0, description="keep warning this long after the last frame that saw a drop")
    drop_caution_m: float = Field(
        4.0, gt=0, description="a drop nearer than this is a WARNING (stop; ~3 s at walking pace), farther a CAUTION")


class FusionConfig(_Section):
    """Uncertainty-guided fusion and forward-path decision (seed 003 Alg. 3, eq. 3.6-3.8)."""

    enabled: bool = False
    tau_u: float = Field(0.3, ge=0, description="depth is trusted where sigma < tau_u (eq. 3.5)")
    clip_low: float = Field(0.4, ge=0, le=1, description="d_min of Alg. 3")
    clip_high: float = Field(0.8, ge=0, le=1, description="d_max of Alg. 3")
    clip_mode: Literal["clip", "rescale"] = Field(
        "clip", description="clip = seed's clip of nearness to [d_min, d_max]; rescale = map it onto [0, 1]")
    dilate: float = Field(0.0, ge=0, le=1, description="extra box growth for L_det (detector.dilate already applies)")
    blur: int = Field(5, ge=1, description="odd Gaussian kernel size (seed 5x5; 1 = off)")
    half_resolution: bool = False
    tau_nav: float = Field(0.4, ge=0, description="obstacle density threshold of eq. 3.8")
    tau_conf: float = Field(0.35, ge=0, description="mean-uncertainty threshold of eq. 3.8")

    @model_validator(mode="after")
    def _check(self) -> FusionConfig:
        if self.clip_low >= self.clip_high:
            raise ValueError(f"fusion.clip_low ({self.clip_low}) must be below fusion.clip_high ({self.clip_high})")
        if self.blur % 2 == 0:
            raise ValueError(f"fusion.blur must be odd, got {self.blur}")
        return self


class GridConfig(_Section):
    """The obstacle matrix (seed 000 §III-C/D); see ``docs/grid.md``."""

    enabled: bool = Field(True, description="build the grid stage")
    source: Literal["auto", "obstacle_map", "score_map", "boxes"] = Field(
        "auto", description="auto = obstacle_map if present, else score_map, else detection boxes")
    rows: int = Field(6, ge=1, le=64)
    cols: int = Field(8, ge=1, le=64)
    min_overlap: float = Field(0.0, ge=0, le=1, description="min fraction of a cell a box must cover")
    score_threshold: float = Field(0.5, ge=0, le=1)
    score_reduce: Literal["max", "mean"] = "max"
    dense_threshold: float = Field(0.5, ge=0, le=1)
    dense_mode: Literal["share", "mean"] = "share"
    dense_share: float = Field(0.1, ge=0, le=1)
    max_range_m: float | None = Field(None, gt=0, description="only obstacles nearer than this are marked")
    smoothing_n: int = Field(5, ge=1, le=300, description="majority-vote window (seed 000 N = 5; 300 = 10 s at 30 fps)")
    direction: bool = True
    direction_rows: int | None = Field(None, ge=1, le=64, description="near-field rows; None = ceil(rows/2)")
    direction_corridor: int | None = Field(None, ge=1, le=64, description="corridor width; None = round(cols/4)")
    direction_forward_cost: float = Field(0.2, ge=0, le=1, description="FORWARD when centre cost <= this")
    direction_stop_cost: float = Field(0.5, ge=0, le=1, description="STOP when no side corridor costs <= this")


class ReasoningConfig(_Section):
    """Zones, tiers, ground hazard and the decision engine (seed 002 §3.4-3.5; see docs/reasoning.md)."""

    enabled: bool = True
    zone_left: float = Field(0.33, gt=0, lt=1, description="Left zone when box centre x / width < this")
    zone_right: float = Field(0.66, gt=0, lt=1, description="Right zone when box centre x / width > this")
    near: float = Field(0.67, ge=0, le=1, description="Near tier when nearness >= this (seed 002 §3.5)")
    far: float = Field(0.33, ge=0, le=1, description="Far tier when nearness < this (seed 002 §3.5)")
    near_m: float = Field(2.0, gt=0, description="metric Near tier when distance < this, metres")
    far_m: float = Field(5.0, gt=0, description="metric Far tier when distance >= this, metres")
    tier_sample: Literal["center", "median"] = Field(
        "center", description="nearness at the box centre pixel (seed) or median of the central half of the box")
    unknown_policy: Literal["caution", "medium", "ignore"] = Field(
        "caution", description="Center objects with unknown distance: advise caution, treat as Medium, or ignore")
    # ground_plane by default: the seed's strip rule calls flat roads and floors a drop (docs/reasoning.md)
    hazard: Literal["seed", "ground_plane", "off"] = "ground_plane"
    hazard_persist_s: float = Field(
        0.2, ge=0, description="a ground drop is reported once the check has flagged it on every frame this long")
    hazard_threshold: float = Field(0.25, ge=0, le=1, description="seed rule: bottom - mid gap that flags a drop")
    collision_zones: list[Literal["left", "center", "right"]] = Field(
        default_factory=lambda: ["center"],
        description="zones in the ego path: a collision WARNING there stops; elsewhere it only cautions")
    plane_threshold: float = Field(
        0.25, gt=0, le=1, description="ground_plane: relative nearness deficit of the mid strip that flags a drop")
    hazard_stride: int = Field(1, ge=1, le=16, description="sample every n-th pixel of the hazard strips")
    class_weights: dict[str, float] = Field(
        default_factory=lambda: {
            "person": 1.0, "pedestrian": 1.0, "car": 1.0, "truck": 1.0, "bus": 1.0, "van": 1.0,
            "motorcycle": 1.0, "bicycle": 0.9, "cyclist": 0.9, "dog": 0.8, "train": 1.0,
        },
        description="class name -> risk weight (unlisted classes use default_class_weight)",
    )
    default_class_weight: float = Field(0.7, ge=0)
    weight_distance: float = Field(1.0, ge=0, description="exponent of proximity in an object's risk")
    weight_class: float = Field(1.0, ge=0, description="exponent of the class weight in an object's risk")
    weight_confidence: float = Field(1.0, ge=0, description="exponent of the confidence in an object's risk")
    language: str = Field("en", description="message vocabulary (clearway.reasoning.messages.VOCABULARY)")
    dwell_s: float = Field(
        1.0, ge=0, description="a milder, sideways or advisory decision takes over only after it has held this long, s")
    clear_dwell_s: float = Field(
        0.5, ge=0, description="a go-on decision (path clear, caution, slight step) replaces a warning after this long")
    spoken_names: dict[str, str] = Field(
        default_factory=dict, description="class -> spoken noun, e.g. {motorcycle = 'motorbike'}; overrides language's")
    spoken_classes: list[str] | None = Field(
        None, description="classes spoken by name; any other class is spoken as the fallback noun ('obstacle')")
    spoken_min_conf: float = Field(0.0, ge=0, le=1, description="detections below this are spoken as 'obstacle'")
    nearfield: bool = Field(False, description="block the path on dense metric depth nearer than nearfield_range_m")
    nearfield_range_m: float = Field(2.0, gt=0, description="dense depth nearer than this is an obstacle, metres")
    nearfield_share: float = Field(
        0.25, gt=0, le=1, description="share of a zone's band pixels nearer than nearfield_range_m that blocks it")
    nearfield_persist_s: float = Field(
        0.1, ge=0, description="the centre counts as blocked once the near-field check has flagged it this long")
    nearfield_rows: tuple[float, float] = Field(
        (0.35, 0.65), description="band of image rows (fractions of the height) that the near-field check looks at")

    floor: bool = Field(False, description="block the path when the reference patch at the bottom of the image is "
                        "not floor (appearance-based floor check, reasoning/floor.py; no model, no depth)")
    floor_rows: tuple[float, float] = Field(
        (0.8, 1.0), description="rows of the floor reference patches (fractions of the height, 0 = top)")
    floor_horizon_y: float = Field(
        0.5, gt=0, lt=1, description="horizon row as a fraction of the height (0.5 = a level camera); a patch whose "
                                     "appearance reaches above it is not floor")
    floor_max_vertical: float = Field(
        0.5, gt=0, le=1, description="a patch with more than this share of its edge energy from near-vertical edges "
                                     "is not floor (0.25 = isotropic texture)")
    floor_min_gradient: float = Field(
        1.0, ge=0, description="patches with a mean gradient under this (|d/dx| + |d/dy|, grey levels per pixel) "
                               "skip the texture test")
    floor_bins: int = Field(32, ge=4, le=256, description="histogram bins per channel (hue, intensity)")
    floor_rare: float = Field(
        0.01, gt=0, lt=1, description="a hue or intensity bin with under this share of the patch's pixels is not floor")
    floor_min_saturation: int = Field(
        30, ge=0, le=255, description="hue counts only where saturation and value are at least this (0-255)")

    @field_validator("nearfield_rows", "floor_rows")
    @classmethod
    def _band(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= value[0] < value[1] <= 1:
            raise ValueError(f"must be two fractions 0 <= top < bottom <= 1, got {value}")
        return value


class CollisionConfig(_Section):
    """Forward-collision warning (seed 004 §2.3, openpilot-style defaults).

    WARNING when the distance is below ``d_safe = v*t_r + v^2/(2a)`` or the time to collision is
    below ``ttc_warning_s``; CAUTION below ``caution_factor * d_safe`` or ``ttc_caution_s``. The distance
    compared is the near end of its uncertainty, ``Z - distance_sigmas * sigma_Z``, where a sigma is known.
    """

    enabled: bool = False
    speed_mps: float = Field(0.0, ge=0, description="ego speed when no per-frame 'ego_speed_mps' extra is given")
    reaction_s: float = Field(1.0, ge=0)
    decel_mps2: float = Field(6.0, gt=0)
    caution_factor: float = Field(1.5, ge=1, description="CAUTION below this multiple of d_safe")
    distance_sigmas: float = Field(2.0, ge=0, description="compare Z - k*sigma with d_safe (sigma: the object's "
                                   "distance_sigma_m from stereo/geometry): an uncertain distance counts as nearer")
    ttc_warning_s: float = Field(2.5, gt=0)
    ttc_caution_s: float = Field(4.0, gt=0)
    ttc_window: int = Field(10, ge=3, description="distance samples per track for the TTC slope")
    ttc_min_samples: int = Field(3, ge=2)
    hysteresis: float = Field(0.2, ge=0, description="a level is left only when 20% past its threshold")
    hold_frames: int = Field(3, ge=1, description="frames a level change must persist")
    cooldown_s: float = Field(5.0, ge=0, description="a WARNING stays latched at least this long")
    track_timeout_s: float = Field(2.0, gt=0, description="forget a track not seen for this long")


class CameraConfig(_Section):
    """The monocular camera model for metric geometry (see docs/geometry.md).

    Intrinsics come from ``calibration`` (any format :func:`clearway.stereo.load_calibration` reads;
    the left camera), else ``focal_px``, else ``hfov_deg``; the principal point defaults to the image
    centre. ``image_size`` is the size (width, height) the calibration, ``focal_px`` and
    ``horizon_row`` refer to; everything is rescaled to the frame size. The horizon is ``horizon_row``
    (pixels of ``image_size``), else ``horizon_y`` (fraction of the height, 0 = top), else it follows
    from ``pitch_deg`` (downward tilt) and the principal point.
    """

    enabled: bool = Field(False, description="run the monocular geometry stage (positions, corridor, TTC)")
    calibration: str | None = Field(None, description="calibration file (OpenCV YAML/JSON, KITTI, Middlebury)")
    focal_px: float | None = Field(None, gt=0, description="focal length in pixels of image_size, if no file")
    hfov_deg: float | None = Field(None, gt=1, lt=179, description="horizontal field of view, if no focal length")
    image_size: tuple[int, int] | None = Field(
        None, description="(width, height) the calibration/focal_px/horizon_row refer to; None = the file's or "
                          "the frame's")
    height_m: float = Field(1.5, gt=0, le=100, description="camera height above the ground plane, metres")
    pitch_deg: float = Field(0.0, ge=-60, le=60, description="downward tilt of the optical axis, degrees")
    horizon_row: float | None = Field(None, description="horizon row in pixels of image_size (overrides pitch)")
    horizon_y: float | None = Field(None, gt=0, lt=1, description="horizon as a fraction of the image height")
    horizon: Literal["fixed", "auto"] = Field(
        "fixed", description="fixed = configured horizon; auto = estimated from lines and objects, configured "
                             "horizon as the fallback")
    horizon_sigma_px: float = Field(
        4.0, gt=0, description="uncertainty of the configured horizon row, pixels of a 640-wide frame")
    pitch_sigma_deg: float = Field(
        3.0, gt=0, le=45, description="horizon auto: how far the real pitch may be from pitch_deg (the prior's "
                                      "spread; a head-mounted camera nods more)")
    lateral_offset_m: float = Field(0.0, description="camera position right of the ego path's centre, metres")

    @model_validator(mode="after")
    def _check(self) -> CameraConfig:
        if self.horizon_row is not None:
            if self.image_size is None:
                raise ValueError("camera.horizon_row needs camera.image_size (or use camera.horizon_y)")
            if not 0 < self.horizon_row < self.image_size[1]:
                raise ValueError(f"camera.horizon_row {self.horizon_row} is outside the image "
                                 f"(0..{self.image_size[1]} rows of camera.image_size)")
        if self.image_size is not None and min(self.image_size) < 2:
            raise ValueError(f"camera.image_size must be positive, got {self.image_size}")
        return self


class GeometryConfig(_Section):
    """Per-object metric position, ego corridor and scale-change TTC (see docs/geometry.md).

    Runs when ``camera.enabled``. Distances from ground contact and class-size priors are combined
    with stereo / depth-model distances by inverse variance.
    """

    corridor: Literal["walker", "vehicle", "robot"] = Field(
        "walker", description="ego corridor: walker = body + margin, vehicle = lane, robot = its width")
    body_width_m: float = Field(0.5, gt=0, description="walker shoulder width, metres")
    body_margin_m: float = Field(0.25, ge=0, description="walker clearance each side, metres")
    lane_half_width_m: float = Field(1.8, gt=0, description="vehicle corridor half-width (lane), metres")
    robot_width_m: float = Field(0.6, gt=0, description="robot width, metres")
    robot_margin_m: float = Field(0.1, ge=0, description="robot clearance each side, metres")
    corridor_range_m: float = Field(60.0, gt=0, description="objects farther than this are never in path")
    priors: dict[str, tuple[float, float]] = Field(
        default_factory=dict, description="class -> (height m, sigma m); overrides the built-in priors")
    size_prior: bool = Field(True, description="use class-size priors as a second distance estimate")
    row_sigma_px: float = Field(1.5, gt=0, description="box-edge localisation sigma, pixels of a 640-wide frame")
    height_sigma_m: float = Field(0.05, ge=0, description="uncertainty of camera.height_m, metres")
    stereo_disparity_sigma_px: float = Field(0.5, gt=0, description="stereo distance sigma from this disparity "
                                             "sigma when stereo gives none")
    depth_rel_sigma: float = Field(0.5, gt=0, description="relative sigma of a depth-model metric distance "
                                   "(FastDepth AbsRel on KITTI is 0.42, docs/depth.md)")
    use_depth_model: bool = Field(True, description="combine depth-model metric distances when present")
    ttc: bool = Field(True, description="time to collision from the scale change of tracked boxes")
    ttc_window: int = Field(8, ge=3, le=120, description="frames of box scale per track for the TTC fit")
    ttc_min_samples: int = Field(5, ge=3, description="fewer frames of a track = no TTC")
    ttc_min_rate: float = Field(0.05, ge=0, description="log-scale growth (1/s) below which the object is "
                                "not approaching (TTC > 20 s)")


class SpeechConfig(_Section):
    """Spoken guidance (seed 002 §3.6; see docs/speech.md)."""

    enabled: bool = False
    backend: Literal["auto", "espeak", "pyttsx3", "gtts", "none"] = Field(
        "auto", description="auto = espeak-ng, else pyttsx3, else silent; gtts is online and never chosen by auto")
    repeat_delay_s: float = Field(4.0, ge=0, description="repeat an unchanged message after this many seconds")
    similarity: float = Field(0.85, ge=0, le=1, description="messages at least this similar count as the same")
    interrupt_critical: bool = Field(True, description="a new CRITICAL message cuts off the one playing")
    stale_after_s: float = Field(1.5, gt=0, description="drop a message not synthesised within this time")
    language: str = "en"
    voice: str | None = Field(None, description="espeak-ng voice name (default: language)")
    rate_wpm: int = Field(175, ge=50, le=500)
    play: bool = Field(False, description="play through aplay/paplay/ffplay when one is installed")
    player: str | None = Field(None, description="player command; default: first of aplay, paplay, ffplay")
    wav: str | None = Field(None, description="write all spoken guidance into this WAV")
    hold_s: float = Field(0.3, ge=0, description="announce a decision once it has held this long (CRITICAL at once)")
    clear_hold_s: float = Field(
        2.5, ge=0, description="the all-clear is spoken (only after a warning) once the way has been open this long")
    reminder_s: float = Field(10.0, ge=0, description="repeat a held warning this often; 0 = never")


class OutputConfig(_Section):
    """Where results go (see ``clearway.io``)."""

    video: str | None = None
    jsonl: str | None = None
    udp: str | None = Field(None, description="host:port for the packed grid message")
    video_thread: bool = Field(True, description="draw and encode the video on its own thread (frame order kept)")
    serial: str | None = Field(None, description="serial device for the packed grid message")
    baudrate: int = 115200
    show: bool = False
    inset: Literal["auto", "depth", "disparity", "none"] = "auto"
    video_fps: float | None = Field(None, gt=0, description="frame rate of the annotated video; None = the source's")
    video_codec: str = Field("mp4v", min_length=4, max_length=4, description="FourCC of the annotated video")
    link_key_file: str | None = Field(
        None, description="file holding the grid link's shared key (hex, >= 16 bytes): messages carry a truncated "
                          "HMAC-SHA256; else $CLEARWAY_LINK_KEY; never the key itself in a config (it is logged)")
    link_stream_id: int | None = Field(None, ge=1, le=2**32 - 1,
                                       description="fixed stream id of the grid link; None = random per run")


class WebConfig(_Section):
    """The web app (``clearway web``; see docs/web.md): what a browser may choose, upload and hold."""

    model_dirs: list[str] = Field(default_factory=list, description="folders whose model files the sidebar "
                                  "offers, besides the registry names and the start-up models' folders")
    max_sessions: int = Field(4, ge=1, le=64, description="browser sessions with their own pipeline at once")
    session_idle_s: float = Field(300.0, gt=0, description="a session unseen this long gives its pipeline up")
    max_upload_mb: int = Field(50, ge=1, le=2000, description="largest upload (Streamlit's server.maxUploadSize)")
    max_image_pixels: int = Field(25_000_000, ge=1, description="largest uploaded image, decoded pixels (w*h)")
    max_video_pixels: int = Field(1920 * 1088, ge=1, description="largest uploaded video frame, pixels (w*h)")
    max_video_frames: int = Field(300, ge=1, description="frames of an uploaded video that are processed")
    refresh_s: float = Field(0.25, gt=0, le=5, description="live page refresh (decision, grid, speech)")
    stale_after_s: float = Field(1.0, gt=0, description="live: no processed frame this long = perception "
                                 "stale, STOP shown and spoken")


class HealthConfig(_Section):
    """Frame health before perception (see ``clearway.health`` and ``docs/reliability.md``).

    Statistics are taken on a grey thumbnail ``thumb_width`` pixels wide (luma 0-255). An unusable
    frame ("camera blocked / unusable") makes the decision STOP with the reason. The defaults sit far
    outside the real footage in ``../shared/data`` (walk video, KITTI, highway, COCO, Middlebury: p99
    luma >= 172, p1 <= 115, std >= 25, Laplacian variance >= 300) and catch a covered lens on its
    first frame.
    """

    enabled: bool = Field(True, description="check every frame (and each camera of a stereo pair)")
    thumb_width: int = Field(160, ge=16, le=1024, description="width of the grey thumbnail the checks use, px")
    black_p99: float = Field(40.0, ge=0, le=255, description="black / covered: 99th-percentile luma below this")
    white_p1: float = Field(220.0, ge=0, le=255, description="white / blinded: 1st-percentile luma above this")
    min_contrast: float = Field(8.0, ge=0, description="no contrast: luma standard deviation below this")
    min_sharpness: float = Field(
        20.0, ge=0, description="no detail (covered, smeared, out of focus): Laplacian variance below this")
    min_size_px: int = Field(32, ge=2, le=4096, description="a decoded frame narrower or lower than this is unusable")
    frozen_s: float = Field(1.0, gt=0, description="live sources: identical frames for this long = frozen camera")


class BridgesConfig(_Section):
    """Robot / drone bridges (``clearway.bridges``): each is off until its target is set."""

    mcap: str | None = Field(None, description="record the ROS 2 topics to this MCAP file (extra 'ros')")
    mcap_compression: Literal["zstd", "lz4", "none"] = "zstd"
    foxglove: str | None = Field(None, description="HOST:PORT of a live Foxglove WebSocket server (extra 'foxglove')")
    foxglove_backlog: int = Field(64, ge=1, description="messages kept per slow Foxglove client (oldest dropped)")
    ros_node: bool = Field(False, description="publish on an rclpy node (needs a sourced ROS 2 install)")
    topic_prefix: str = Field("/clearway", pattern=r"^(/[A-Za-z][A-Za-z0-9_]*)+$", description="ROS topic namespace")
    frame_id: str = Field("clearway_camera_optical", min_length=1, description="camera optical frame (REP 103)")
    grid_frame_id: str = Field("clearway_grid", min_length=1, description="frame of the OccupancyGrid")
    image: bool = Field(True, description="publish the camera image (sensor_msgs/CompressedImage, JPEG)")
    jpeg_quality: int = Field(80, ge=1, le=100)
    camera_hfov_deg: float = Field(60.0, gt=0, lt=180,
                                   description="horizontal field of view, degrees, when no stereo calibration "
                                               "gives the focal length")
    queue: int = Field(8, ge=1, le=256, description="frames waiting for encoding (live bridges drop the oldest; "
                                                    "an MCAP recording waits instead)")
    nice: int = Field(10, ge=0, le=19, description="CPU niceness added to the recording / Foxglove work (the bridges "
                                                   "process and thread) so that it yields the cores to the frame loop; "
                                                   "0 = the frame loop's priority. MAVLink and a ROS node keep it")
    mavlink: str | None = Field(None, description="pymavlink connection, e.g. udpout:127.0.0.1:14550 (extra 'mavlink')")
    mavlink_baud: int = Field(57600, ge=1, description="baud rate of a serial MAVLink connection")
    mavlink_rate_hz: float = Field(10.0, gt=0, le=100, description="OBSTACLE_DISTANCE messages per second, at most")
    mavlink_min_distance_m: float = Field(0.3, gt=0, description="nearest reportable distance, metres")
    mavlink_max_distance_m: float | None = Field(None, gt=0, description="farthest reportable distance, metres; "
                                                                          "None = grid.max_range_m, else 20")
    mavlink_system_id: int = Field(1, ge=1, le=255)
    mavlink_component_id: int = Field(196, ge=1, le=255, description="196 = MAV_COMP_ID_OBSTACLE_AVOIDANCE")
    mavlink_fail_safe: Literal["blocked", "unknown"] = Field(
        "blocked", description="what a fail-safe frame reports: an obstacle at min distance, or UINT16_MAX")

    @property
    def requested(self) -> bool:
        return bool(self.mcap or self.foxglove or self.mavlink or self.ros_node)


class StageSpec(_Section):
    """A user stage plugged in by import path ``package.module:factory``."""

    group: Literal["perception", "mapping", "reasoning", "outputs"]
    factory: str
    options: dict[str, Any] = Field(default_factory=dict)


class PipelineConfig(_Section):
    concurrent: bool = Field(True, description="run detection and depth concurrently")
    # 0.5 s: the watchdog's STOP reaches the link stale_after_s + one frame + its 50 ms tick after a stall,
    # so every preset's controller hears it within 1 s (docs/reliability.md)
    stale_after_s: float = Field(0.5, gt=0, description="safe stop when perception is older than this, s")
    max_frames: int | None = Field(None, ge=1, description="stop the run after this many processed frames")
    allow_blind: bool = Field(
        False, description="start even when the perception stages cannot see obstacles (e.g. a face-only "
        "detector); without it such a pipeline is refused at start-up")
    extra_stages: list[StageSpec] = Field(default_factory=list)


class Config(_Section):
    """The whole configuration. ``Config()`` is a valid, detector-less default."""

    preset: str | None = None
    source: SourceConfig = Field(default_factory=SourceConfig)
    detector: DetectorConfig = Field(default_factory=DetectorConfig)
    depth: DepthConfig = Field(default_factory=DepthConfig)
    stereo: StereoConfig = Field(default_factory=StereoConfig)
    fusion: FusionConfig = Field(default_factory=FusionConfig)
    grid: GridConfig = Field(default_factory=GridConfig)
    reasoning: ReasoningConfig = Field(default_factory=ReasoningConfig)
    collision: CollisionConfig = Field(default_factory=CollisionConfig)
    speech: SpeechConfig = Field(default_factory=SpeechConfig)
    web: WebConfig = Field(default_factory=WebConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    health: HealthConfig = Field(default_factory=HealthConfig)
    bridges: BridgesConfig = Field(default_factory=BridgesConfig)
    pipeline: PipelineConfig = Field(default_factory=PipelineConfig)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    geometry: GeometryConfig = Field(default_factory=GeometryConfig)

    @model_validator(mode="after")
    def _check(self) -> Config:
        if self.reasoning.zone_left >= self.reasoning.zone_right:
            raise ValueError("reasoning.zone_left must be below reasoning.zone_right")
        if self.reasoning.far >= self.reasoning.near:
            raise ValueError("reasoning.far must be below reasoning.near")
        return self

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


# --------------------------------------------------------------------------- loading


def _format_error(exc: ValidationError, prefix: str = "") -> str:
    lines = []
    for err in exc.errors():
        key = ".".join([prefix] * bool(prefix) + [str(p) for p in err["loc"]]) or "<config>"
        if err["type"] == "extra_forbidden":
            lines.append(f"unknown key '{key}'")
        else:
            lines.append(f"'{key}': {err['msg']} (got {err.get('input')!r})")
    return "invalid config: " + "; ".join(lines)


def field_default(section: type[BaseModel], name: str) -> Any:
    """The default of the config field ``section.name``: the one place a setting's default is written.

    Code outside this module that needs a setting's default (a dataclass mirroring a section, a
    widget's initial value) reads it here instead of repeating the number.
    """
    return section.model_fields[name].get_default(call_default_factory=True)


def check_fields(section: type[BaseModel], prefix: str, **values: Any) -> None:
    """Validate ``values`` against the constraints of ``section``'s fields (the config model is the one
    home of every check); :class:`ConfigError` names the key as ``prefix.name``."""
    try:
        section.model_validate(values)
    except ValidationError as exc:
        raise ConfigError(_format_error(exc, prefix)) from None


def deep_merge(base: dict[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with nested ``update`` merged in (later values win, tables merge)."""
    out = dict(base)
    for k, v in update.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(dict(out[k]), v)
        else:
            out[k] = v
    return out


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML (``.toml``) or YAML (``.yaml``/``.yml``) file into a dict."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text) or {}
        else:
            data = tomllib.loads(text)
    except Exception as exc:
        raise ConfigError(f"cannot parse {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a table/mapping")
    return data


def preset_dict(name: str) -> dict[str, Any]:
    """The raw settings of a shipped preset."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}'; choose one of {', '.join(PRESETS)}")
    text = resources.files("clearway.presets").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    data["preset"] = name
    return data


def parse_override(item: str) -> dict[str, Any]:
    """``"grid.rows=9"`` -> ``{"grid": {"rows": 9}}``; the value is read as TOML, else as a string."""
    if "=" not in item:
        raise ConfigError(f"override '{item}' must look like section.key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"override '{item}' has no key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    node: dict[str, Any] = {}
    cur = node
    parts = key.split(".")
    for p in parts[:-1]:
        cur[p] = {}
        cur = cur[p]
    cur[parts[-1]] = value
    return node


def load_config(
    path: str | Path | None = None,
    preset: str | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
) -> Config:
    """Build a validated :class:`Config` from a preset, a file and overrides."""
    data: dict[str, Any] = {}
    file_data = read_config_file(path) if path is not None else {}
    preset = preset or file_data.get("preset")
    if preset:
        data = preset_dict(preset)
    data = deep_merge(data, file_data)
    if isinstance(overrides, Mapping):
        data = deep_merge(data, overrides)
    else:
        for item in overrides:
            data = deep_merge(data, parse_override(item))
    return config_from_dict(data)


def config_from_dict(data: Mapping[str, Any]) -> Config:
    try:
        return Config.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(_format_error(exc)) from None


def with_overrides(config: Config, overrides: Mapping[str, Any]) -> Config:
    """A copy of ``config`` with nested ``overrides`` applied and re-validated."""
    return config_from_dict(deep_merge(config.to_dict(), overrides))
