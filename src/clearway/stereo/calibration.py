"""Stereo calibration: the :class:`StereoCalibration` record, readers for common formats, YAML writer.

Conventions: intrinsics ``K`` are 3x3 in pixels; ``R``, ``T`` map left-camera coordinates into the
right camera (OpenCV ``stereoCalibrate``: ``X_right = R @ X_left + T``), ``T`` in **metres**, so a
horizontal rig has ``T ~ [-B, 0, 0]``. ``image_size`` is ``(width, height)`` in pixels.

Formats read by :func:`load_calibration` (auto-detected from the content):

* OpenCV ``FileStorage`` YAML / JSON (``K1 D1 K2 D2 R T`` + ``image_size`` or ``width``/``height``),
  also plain YAML/JSON with nested lists;
* KITTI object ``calib/*.txt`` (``P2``/``P3`` rectified projections, already rectified);
* KITTI raw ``calib_cam_to_cam.txt`` (``P_rect_02``/``P_rect_03``; any camera pair, e.g. DrivingStereo's 101/103);
* Middlebury ``calib.txt`` (``cam0``, ``cam1``, ``doffs``, ``baseline`` in mm).

Rectified formats give ``R = I``, zero distortion and ``rectified = True``.

**Image size.** Every calibration belongs to one image size. Formats that carry none (KITTI object)
load with ``size_known = False``; :meth:`StereoCalibration.with_image_size` fixes it from the first
frame as captured (before any resize). :meth:`StereoCalibration.rescaled` gives the same rig at
another frame size (focal length, principal point and ``doffs`` scale; the baseline does not).

**Plausibility** (:func:`check_plausible`, run by :func:`load_calibration`): the baseline must lie in
1 cm - 2 m (``min_baseline_m`` / ``max_baseline_m``, config ``stereo.min_baseline_m`` /
``stereo.max_baseline_m``) and the focal length between 0.05 and 12 image widths (a horizontal field of
view of about 5-170 degrees); otherwise a :class:`CalibrationError` names the file and the value.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CalibrationError, InputError


@dataclass
class StereoCalibration:
    """A calibrated stereo rig.

    Attributes:
        K1, K2: 3x3 camera matrices of the left/right camera, pixels.
        D1, D2: distortion coefficients (OpenCV order k1 k2 p1 p2 [k3 ...]).
        R: 3x3 rotation left -> right.  T: (3,) translation left -> right, metres.
        image_size: ``(width, height)`` in pixels the calibration belongs to.
        rectified: True when the images are already rectified (KITTI, Middlebury, DrivingStereo).
        doffs: disparity offset, px (Middlebury ``cx1 - cx0``); ``Z = f*B/(d + doffs)``.
        source: file and format it was read from.
        notes: remarks made while loading (e.g. which baseline was trusted).
        size_known: False when the file has no image size (KITTI object); :meth:`with_image_size`
            sets it from the first frame as captured.
        ndisp: disparity range the file states (Middlebury ``ndisp``) at ``image_size``, px; ``None``.
    """

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    image_size: tuple[int, int]
    rectified: bool = False
    doffs: float = 0.0
    source: str = ""
    notes: list[str] = field(default_factory=list)
    size_known: bool = True
    ndisp: int | None = None

    def __post_init__(self) -> None:
        self.K1 = _mat(self.K1, (3, 3), "K1")
        self.K2 = _mat(self.K2, (3, 3), "K2")
        self.R = _mat(self.R, (3, 3), "R")
        self.T = _mat(self.T, None, "T").reshape(-1)
        self.D1 = _mat(self.D1, None, "D1").reshape(-1)
        self.D2 = _mat(self.D2, None, "D2").reshape(-1)
        if self.T.size != 3:
            raise CalibrationError(f"T must have 3 values, got {self.T.size}")
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))
        self.doffs = float(self.doffs)
        self.validate()

    # ------------------------------------------------------------------ derived values

    @property
    def focal_px(self) -> float:
        """Focal length of the rectified left camera, pixels."""
        if self.rectified:
            return float(self.K1[0, 0])
        return float(self.rectification()["P1"][0, 0])

    @property
    def baseline_m(self) -> float:
        """Distance between the camera centres, metres."""
        return float(np.linalg.norm(self.T))

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(cx, cy)`` of the rectified left camera, pixels."""
        P = self.K1 if self.rectified else self.rectification()["P1"]
        return float(P[0, 2]), float(P[1, 2])

    def rectification(self) -> dict[str, np.ndarray]:
        """``R1 R2 P1 P2 Q`` from ``cv2.stereoRectify`` (zero-disparity, alpha 0), cached."""
        cached = getattr(self, "_rect", None)
        if cached is not None:
            return cached
        import cv2

        R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
            self.K1, self.D1, self.K2, self.D2, self.image_size, self.R, self.T.reshape(3, 1),
            flags=cv2.CALIB_ZERO_DISPARITY, alpha=0,
        )
        self._rect = {"R1": R1, "R2": R2, "P1": P1, "P2": P2, "Q": Q}
        return self._rect

    def scaled(self, sx: float, sy: float | None = None) -> StereoCalibration:
        """The same rig for images resized by ``sx`` (and ``sy``); intrinsics and doffs scale, T does not.

        Pixel-centre convention (as ``cv2.resize``): ``c' = (c + 0.5) * s - 0.5`` for the principal
        point, ``f' = f * s``, ``doffs' = doffs * sx``; ``ndisp`` scales with ``sx`` (rounded up).
        """
        sy = sx if sy is None else sy
        S = np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1.0]])
        w, h = self.image_size
        K1, K2 = S @ self.K1, S @ self.K2
        return StereoCalibration(K1, self.D1, K2, self.D2, self.R, self.T,
                                 (round(w * sx), round(h * sy)), self.rectified, self.doffs * sx, self.source,
                                 [*self.notes, f"scaled by {sx:g} x {sy:g}"], self.size_known,
                                 None if self.ndisp is None else math.ceil(self.ndisp * sx))

    def rescaled(self, width: int, height: int, aspect_tolerance: float = 0.01) -> StereoCalibration:
        """The same rig for frames resized to ``width x height`` pixels (the public resize API).

        Raises :class:`CalibrationError` when the size is unknown (call :meth:`with_image_size` first)
        or the aspect ratio differs by more than ``aspect_tolerance`` (a calibration for another
        camera mode or a crop, which no rescale can fix).
        """
        if not self.size_known:
            raise CalibrationError(f"calibration {self.source or ''} has no image size: call "
                                   f"with_image_size(width, height) with the size of the frames as captured")
        w, h = self.image_size
        width, height = int(width), int(height)
        if (width, height) == (w, h):
            return self
        sx, sy = width / w, height / h
        if abs(sx - sy) > aspect_tolerance * max(sx, sy):
            raise CalibrationError(f"frames are {width}x{height} but the calibration ({self.source or 'given'}) is "
                                   f"for {w}x{h}: the aspect ratio differs ({width / height:.3f} vs {w / h:.3f}), "
                                   f"so it is for another resolution or a crop; calibrate at this size")
        return self.scaled(sx, sy)

    def with_image_size(self, width: int, height: int) -> StereoCalibration:
        """This calibration with its image size fixed to ``width x height`` (the frames as captured).

        For formats without a size (KITTI object). Refuses a size the intrinsics cannot belong to:
        the principal point must lie in the central 60 % of the image (a calibration made for a
        larger frame put on a resized one has ``cx`` near or beyond the right edge).
        """
        width, height = int(width), int(height)
        cx, cy = float(self.K1[0, 2]), float(self.K1[1, 2])
        if not (abs(cx - width / 2) <= 0.3 * width and abs(cy - height / 2) <= 0.3 * height):
            raise CalibrationError(
                f"calibration {self.source or ''}: principal point ({cx:.1f}, {cy:.1f}) px does not fit "
                f"{width}x{height} frames (it must lie in the central 60 % of the image): the calibration is "
                f"for another resolution; give the frames at their captured size or a calibration with an "
                f"image size")
        out = dataclasses.replace(self, image_size=(width, height), size_known=True,
                                  notes=[*self.notes, f"image size {width}x{height} from the first frame"])
        check_plausible(out)
        return out

    # ------------------------------------------------------------------ checks

    def validate(self) -> None:
        """Raise :class:`CalibrationError` for a physically impossible calibration."""
        for name in ("K1", "K2", "R", "T", "D1", "D2"):
            if not np.isfinite(getattr(self, name)).all():
                raise CalibrationError(f"calibration {name} contains NaN or infinite values ({self.source})")
        for name, K in (("K1", self.K1), ("K2", self.K2)):
            if not (K[0, 0] > 0 and K[1, 1] > 0):
                raise CalibrationError(f"focal length must be positive, {name} has fx={K[0, 0]}, fy={K[1, 1]}"
                                       f" ({self.source})")
        signed = -float(self.T[0]) if self.rectified else self.baseline_m
        if not signed > 0:
            hint = " (left and right swapped?)" if signed < 0 else ""
            raise CalibrationError(f"stereo baseline must be positive, got {signed:g} m{hint} ({self.source})")
        if not np.allclose(self.R @ self.R.T, np.eye(3), atol=1e-3):
            raise CalibrationError(f"R is not a rotation matrix ({self.source})")
        w, h = self.image_size
        if w <= 0 or h <= 0:
            raise CalibrationError(f"image size must be positive, got {w}x{h} ({self.source})")

    def check_frame(self, width: int, height: int) -> None:
        """Raise :class:`InputError` when frames do not have the calibrated size (if the file gave one)."""
        if self.size_known and (int(width), int(height)) != self.image_size:
            w, h = self.image_size
            raise InputError(f"frames are {width}x{height} but the calibration ({self.source or 'given'}) is for "
                             f"{w}x{h}; calibrate at this size or resize the frames")

    # ------------------------------------------------------------------ I/O

    def save_yaml(self, path: str | Path, rms: float | None = None) -> Path:
        """Write an OpenCV ``FileStorage`` YAML (readable by ``cv2.FileStorage`` and :func:`load_calibration`)."""
        import cv2

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            from ..errors import OutputError

            raise OutputError(f"cannot write calibration to {path}")
        fs.write("image_width", self.image_size[0])
        fs.write("image_height", self.image_size[1])
        for name in ("K1", "D1", "K2", "D2", "R"):
            value = np.asarray(getattr(self, name), np.float64)
            fs.write(name, value.reshape(1, -1) if name.startswith("D") else value)
        fs.write("T", self.T.reshape(3, 1).astype(np.float64))
        fs.write("rectified", int(self.rectified))
        fs.write("doffs", self.doffs)
        fs.write("units", "T in metres")
        if rms is not None:
            fs.write("rms_px", float(rms))
        fs.release()
        return path


# --------------------------------------------------------------------------- plausibility

MIN_BASELINE_M = 0.01
MAX_BASELINE_M = 2.0
FOCAL_WIDTHS = (0.05, 12.0)  # f / width: horizontal field of view about 170 .. 5 degrees


def check_plausible(calib: StereoCalibration, min_baseline_m: float = MIN_BASELINE_M,
                    max_baseline_m: float = MAX_BASELINE_M) -> StereoCalibration:
    """Raise :class:`CalibrationError` (naming the file and the value) for an implausible rig.

    * baseline outside ``[min_baseline_m, max_baseline_m]`` (default 1 cm - 2 m: phone and
      glasses rigs to wide vehicle rigs; a value 1000x off is a mm/m mix-up);
    * focal length outside 0.05-12 image widths (only when the image size is known).
    """
    src = calib.source or "calibration"
    b = calib.baseline_m
    if not (min_baseline_m <= b <= max_baseline_m):
        hint = " (translation in mm instead of m?)" if b > max_baseline_m * 100 else ""
        raise CalibrationError(f"{src}: stereo baseline {b:.4g} m is outside the plausible {min_baseline_m:g}-"
                               f"{max_baseline_m:g} m{hint}; set stereo.min_baseline_m / stereo.max_baseline_m "
                               f"if the rig really is that size")
    if calib.size_known:
        w = calib.image_size[0]
        for name, K in (("K1", calib.K1), ("K2", calib.K2)):
            f = float(K[0, 0])
            if not (FOCAL_WIDTHS[0] * w <= f <= FOCAL_WIDTHS[1] * w):
                raise CalibrationError(f"{src}: focal length {f:g} px ({name}) is implausible for {w}-px wide "
                                       f"images (expected {FOCAL_WIDTHS[0] * w:g}-{FOCAL_WIDTHS[1] * w:g} px): the "
                                       f"calibration is for another resolution or corrupt")
    return calib


# --------------------------------------------------------------------------- helpers


def _mat(value: Any, shape: tuple[int, int] | None, name: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"calibration {name} is not numeric: {exc}") from None
    if shape is not None:
        if a.size != shape[0] * shape[1]:
            raise CalibrationError(f"calibration {name} must be {shape[0]}x{shape[1]}, got shape {a.shape}")
        a = a.reshape(shape)
    return a


def rectified_calibration(focal_px: float, baseline_m: float, image_size: tuple[int, int],
                          cx: float | None = None, cy: float | None = None, doffs: float = 0.0,
                          source: str = "") -> StereoCalibration:
    """A calibration for an already rectified pair from focal length and baseline alone."""
    w, h = image_size
    cx = (w - 1) / 2 if cx is None else cx
    cy = (h - 1) / 2 if cy is None else cy
    K = np.array([[focal_px, 0, cx], [0, focal_px, cy], [0, 0, 1]], np.float64)
    K2 = K.copy()
    K2[0, 2] = cx + doffs
    return StereoCalibration(K, np.zeros(5), K2, np.zeros(5), np.eye(3), [-baseline_m, 0, 0], (w, h),
                             rectified=True, doffs=doffs, source=source)


def _numbers(text: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)])


def _key_values(text: str) -> dict[str, str]:
    """``key: values`` lines (KITTI) -> dict of raw value strings."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            out[k.strip()] = v.strip()
    return out


def _from_projections(P_left: np.ndarray, P_right: np.ndarray, image_size: tuple[int, int], source: str,
                      notes: list[str] | None = None, baseline_m: float | None = None) -> StereoCalibration:
    f = P_left[0, 0]
    if not f > 0:
        raise CalibrationError(f"focal length must be positive, got P[0,0] = {f} ({source})")
    b = (P_left[0, 3] - P_right[0, 3]) / f if baseline_m is None else baseline_m
    K1 = P_left[:, :3].copy()
    K2 = P_right[:, :3].copy()
    return StereoCalibration(K1, np.zeros(5), K2, np.zeros(5), np.eye(3), [-b, 0, 0], image_size, rectified=True,
                             doffs=float(K2[0, 2] - K1[0, 2]), source=source, notes=notes or [])


# --------------------------------------------------------------------------- readers


def load_kitti_object(path: str | Path, image_size: tuple[int, int] | None = None) -> StereoCalibration:
    """KITTI object ``calib/*.txt``: left = camera 2 (``P2``), right = camera 3 (``P3``), rectified.

    ``f = P2[0,0]``, ``B = (P2[0,3] - P3[0,3]) / f``. The file has no image size; KITTI's is
    about 1242x375 (it varies by a few pixels per drive), so ``size_known`` is False unless
    ``image_size`` is passed: frames of other sizes are then taken as they are, not rescaled.
    """
    path = Path(path)
    kv = _key_values(_read_text(path))
    try:
        P2 = _numbers(kv["P2"]).reshape(3, 4)
        P3 = _numbers(kv["P3"]).reshape(3, 4)
    except (KeyError, ValueError) as exc:
        raise CalibrationError(f"{path}: not a KITTI object calib file (needs P2 and P3 with 12 values): {exc}") \
            from None
    calib = _from_projections(P2, P3, image_size or (1242, 375), f"{path} (KITTI object)")
    calib.size_known = image_size is not None
    return calib


def load_kitti_raw(path: str | Path, left: str | None = None, right: str | None = None) -> StereoCalibration:
    """KITTI raw ``calib_cam_to_cam.txt`` (or the same layout with other camera ids, e.g. DrivingStereo).

    Uses the rectified projections ``P_rect_<left>``/``P_rect_<right>`` (default cameras 02/03, else the
    first and last camera in the file) and the rectified size ``S_rect_<left>``. The baseline comes from
    the projections; when the raw translations ``T_<id>`` disagree with it by more than 2 % (DrivingStereo's
    half-size files keep the full-size ``P_rect[0,3]``) the baseline ``|T_right - T_left|`` is used instead
    and a note says so.
    """
    path = Path(path)
    kv = _key_values(_read_text(path))
    ids = sorted({k[len("P_rect_"):] for k in kv if k.startswith("P_rect_")})
    if len(ids) < 2:
        raise CalibrationError(f"{path}: not a KITTI raw calib_cam_to_cam file (needs two P_rect_xx entries)")
    if left is None or right is None:
        left, right = ("02", "03") if {"02", "03"} <= set(ids) else (ids[0], ids[-1])
    try:
        Pl = _numbers(kv[f"P_rect_{left}"]).reshape(3, 4)
        Pr = _numbers(kv[f"P_rect_{right}"]).reshape(3, 4)
        size = tuple(round(v) for v in _numbers(kv[f"S_rect_{left}"])[:2])
    except (KeyError, ValueError) as exc:
        raise CalibrationError(f"{path}: incomplete KITTI raw calibration for cameras {left}/{right}: {exc}") \
            from None
    notes: list[str] = []
    b_proj = (Pl[0, 3] - Pr[0, 3]) / Pl[0, 0]
    baseline = None
    if f"T_{left}" in kv and f"T_{right}" in kv:
        b_t = float(np.linalg.norm(_numbers(kv[f"T_{right}"]) - _numbers(kv[f"T_{left}"])))
        if b_t > 0 and abs(b_proj - b_t) > 0.02 * b_t:
            baseline = b_t
            notes.append(f"baseline from |T_{right} - T_{left}| = {b_t:.4f} m; P_rect gives {b_proj:.4f} m "
                         f"(P_rect[0,3] not rescaled with the image?)")
    return _from_projections(Pl, Pr, size, f"{path} (KITTI raw, cameras {left}/{right})", notes, baseline)


def load_middlebury(path: str | Path) -> StereoCalibration:
    """Middlebury (2014 / MiddEval3) ``calib.txt``: ``cam0``, ``cam1``, ``doffs``, ``baseline`` (mm), size.

    ``Z = baseline * f / (d + doffs)`` with ``doffs = cx1 - cx0``.
    """
    path = Path(path)
    text = _read_text(path)
    vals: dict[str, str] = {}
    for m in re.finditer(r"(\w+)\s*=\s*(\[[^\]]*\]|[^\s\[]+)", text):
        vals[m.group(1)] = m.group(2)
    try:
        K0 = _numbers(vals["cam0"]).reshape(3, 3)
        K1 = _numbers(vals["cam1"]).reshape(3, 3)
        baseline_m = float(vals["baseline"]) / 1000.0
        size = (int(float(vals["width"])), int(float(vals["height"])))
    except (KeyError, ValueError) as exc:
        raise CalibrationError(f"{path}: not a Middlebury calib.txt (needs cam0, cam1, baseline, width, height): "
                               f"{exc}") from None
    doffs = float(vals["doffs"]) if "doffs" in vals else float(K1[0, 2] - K0[0, 2])
    ndisp = int(float(vals["ndisp"])) if "ndisp" in vals else None
    return StereoCalibration(K0, np.zeros(5), K1, np.zeros(5), np.eye(3), [-baseline_m, 0, 0], size,
                             rectified=True, doffs=doffs, source=f"{path} (Middlebury)", ndisp=ndisp)


_ALIASES = {
    "K1": ("K1", "M1", "cameraMatrix1", "camera_matrix_left", "left_camera_matrix"),
    "D1": ("D1", "dist1", "distCoeffs1", "dist_coeffs_left", "left_distortion"),
    "K2": ("K2", "M2", "cameraMatrix2", "camera_matrix_right", "right_camera_matrix"),
    "D2": ("D2", "dist2", "distCoeffs2", "dist_coeffs_right", "right_distortion"),
    "R": ("R", "rotation"),
    "T": ("T", "translation"),
}


def _opencv_matrix(node: Any) -> Any:
    if isinstance(node, dict) and "data" in node and "rows" in node and "cols" in node:
        return np.asarray(node["data"], np.float64).reshape(int(node["rows"]), int(node["cols"]))
    if isinstance(node, dict) and "data" in node and "sizes" in node:  # opencv-nd-matrix
        return np.asarray(node["data"], np.float64).reshape([int(v) for v in np.atleast_1d(node["sizes"])])
    return node


def calibration_from_dict(d: dict[str, Any], source: str = "") -> StereoCalibration:
    """Build a calibration from an OpenCV-style mapping (matrices as nested lists or ``opencv-matrix`` nodes)."""
    d = {k: _opencv_matrix(v) for k, v in d.items()}
    found: dict[str, Any] = {}
    for key, names in _ALIASES.items():
        for n in names:
            if n in d:
                found[key] = d[n]
                break
        else:
            if key in ("D1", "D2"):
                found[key] = np.zeros(5)
            else:
                raise CalibrationError(f"{source}: calibration is missing {key} (also tried {', '.join(names[1:])})")
    if "image_size" in d or "imageSize" in d:
        size = np.asarray(d.get("image_size", d.get("imageSize")), np.float64).reshape(-1)
    elif "image_width" in d or "width" in d:
        size = np.array([d.get("image_width", d.get("width")), d.get("image_height", d.get("height"))], np.float64)
    else:
        raise CalibrationError(f"{source}: calibration is missing the image size (image_size: [w, h])")
    T = np.asarray(found["T"], np.float64).reshape(-1)
    units = str(d.get("units", "")).lower()
    notes = []
    if "mm" in units.split() or units.startswith("mm"):
        T = T / 1000.0
        notes.append("T converted from mm to m")
    return StereoCalibration(found["K1"], found["D1"], found["K2"], found["D2"], found["R"], T,
                             (int(size[0]), int(size[1])), rectified=bool(int(d.get("rectified", 0))),
                             doffs=float(d.get("doffs", 0.0)), source=source, notes=notes)


def _yaml_loader():  # a SafeLoader that understands OpenCV's !!opencv-matrix and %YAML:1.0 header
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def matrix(loader, node):
        return loader.construct_mapping(node, deep=True)

    Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", matrix)
    Loader.add_constructor("tag:yaml.org,2002:opencv-nd-matrix", matrix)
    return Loader


def load_opencv(path: str | Path) -> StereoCalibration:
    """OpenCV ``FileStorage`` YAML/JSON or plain YAML/JSON with ``K1 D1 K2 D2 R T`` and the image size."""
    path = Path(path)
    text = _read_text(path)
    try:
        if text.lstrip().startswith("{"):
            data = json.loads(text)
        else:
            import yaml

            body = re.sub(r"^%YAML[: ]1\.\d\s*\n", "", text)
            body = body.replace("---\n", "", 1) if body.startswith("---") else body
            data = yaml.load(body, Loader=_yaml_loader())
    except Exception as exc:
        raise CalibrationError(f"cannot parse calibration {path}: {exc}") from None
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: calibration must be a mapping at the top level")
    return calibration_from_dict(data, f"{path} (OpenCV)")


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise CalibrationError(f"calibration file not found: {path}")
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration file {path}: {exc}") from None


def detect_format(path: str | Path) -> str:
    """``"opencv"``, ``"kitti_object"``, ``"kitti_raw"`` or ``"middlebury"`` from the file content."""
    path = Path(path)
    text = _read_text(path)
    if re.search(r"^\s*P_rect_\w+\s*:", text, re.M):
        return "kitti_raw"
    if re.search(r"^\s*P2\s*:", text, re.M) and re.search(r"^\s*P3\s*:", text, re.M):
        return "kitti_object"
    if re.search(r"cam0\s*=", text) and "baseline" in text:
        return "middlebury"
    if path.suffix.lower() in (".yaml", ".yml", ".json") or text.lstrip().startswith(("{", "%YAML")) \
            or re.search(r"^\s*K1\s*:", text, re.M):
        return "opencv"
    raise CalibrationError(f"{path}: unknown calibration format (expected OpenCV YAML/JSON, KITTI object, "
                           f"KITTI raw calib_cam_to_cam or Middlebury calib.txt)")


def load_calibration(path: str | Path, *, min_baseline_m: float = MIN_BASELINE_M,
                     max_baseline_m: float = MAX_BASELINE_M, **options: Any) -> StereoCalibration:
    """Read a stereo calibration in any supported format (auto-detected), validate it and check that
    it is plausible (:func:`check_plausible`: baseline in ``[min_baseline_m, max_baseline_m]``, focal
    length vs image size). ``options`` go to the format's reader (e.g. ``image_size`` for KITTI object)."""
    fmt = detect_format(path)
    loader = {"opencv": load_opencv, "kitti_object": load_kitti_object, "kitti_raw": load_kitti_raw,
              "middlebury": load_middlebury}[fmt]
    return check_plausible(loader(path, **options), min_baseline_m, max_baseline_m)
