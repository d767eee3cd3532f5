"""The monocular camera model: intrinsics, mounting height and pitch, rescaled with the frame.

Conventions (used by every module of :mod:`clearway.geometry`):

* pixels: ``u`` right, ``v`` down, origin at the top-left of the frame the boxes are in;
* camera frame: OpenCV's, ``x`` right, ``y`` down, ``z`` along the optical axis;
* **ego frame** (what positions are reported in): the camera frame rotated by the pitch so that it is
  level with the ground: ``X`` right, ``Y`` down, ``Z`` forward along the ground, metres, origin at
  the camera; the ground plane is ``Y = height_m``;
* ``pitch`` is the downward tilt of the optical axis in radians; the horizon (the image of the
  directions with ``Y = 0``) is the row ``v_h = cy - fy * tan(pitch)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera over a flat ground.

    Attributes:
        fx, fy: focal lengths, pixels of an image ``width x height``.
        cx, cy: principal point, pixels.
        width, height: image size the numbers above refer to, pixels.
        height_m: camera height above the ground plane, metres (> 0).
        pitch_rad: downward tilt of the optical axis, radians.
        lateral_offset_m: camera position right of the ego path's centre line, metres.
        source: where the intrinsics came from.
        notes: remarks made while building the model (assumed sizes, rescaling).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    height_m: float
    pitch_rad: float = 0.0
    lateral_offset_m: float = 0.0
    source: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy", "height_m", "pitch_rad", "lateral_offset_m"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"camera {name} must be finite, got {getattr(self, name)}")
        if not (self.fx > 0 and self.fy > 0):
            raise ConfigError(f"camera focal length must be positive, got fx={self.fx}, fy={self.fy} "
                              f"({self.source or 'camera.focal_px / camera.hfov_deg'})")
        if not self.height_m > 0:
            raise ConfigError(f"camera.height_m must be positive, got {self.height_m}")
        if self.width < 2 or self.height < 2:
            raise ConfigError(f"camera image size must be positive, got {self.width}x{self.height}")
        if abs(self.pitch_rad) >= math.radians(80):
            raise ConfigError(f"camera pitch {math.degrees(self.pitch_rad):.1f} deg is not plausible")

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_fov(cls, hfov_deg: float, width: int, height: int, height_m: float, pitch_rad: float = 0.0,
                 **kw) -> CameraModel:
        """Square pixels, principal point at the image centre, ``f = (w/2) / tan(hfov/2)``."""
        if not 1.0 < hfov_deg < 179.0:
            raise ConfigError(f"camera.hfov_deg must be in (1, 179), got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        kw.setdefault("source", f"camera.hfov_deg={hfov_deg:g}")
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height, height_m, pitch_rad, **kw)

    # ------------------------------------------------------------------ derived values

    @property
    def horizon_row(self) -> float:
        """Row of the horizon, pixels (may lie outside the image for a steep pitch)."""
        return self.cy - self.fy * math.tan(self.pitch_rad)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    def with_horizon(self, row: float) -> CameraModel:
        """The same camera with the pitch that puts the horizon at ``row`` (pixels)."""
        return replace(self, pitch_rad=math.atan((self.cy - float(row)) / self.fy))

    def scaled(self, width: int, height: int) -> CameraModel:
        """The model for the image resized to ``width x height`` (intrinsics scale, pitch does not)."""
        if (int(width), int(height)) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        return replace(self, fx=self.fx * sx, fy=self.fy * sy, cx=self.cx * sx, cy=self.cy * sy,
                       width=int(width), height=int(height),
                       notes=(*self.notes, f"rescaled {self.width}x{self.height} -> {width}x{height}"))

    # ------------------------------------------------------------------ rays

    def rays(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ego-frame directions ``(a, b, c)`` of the rays through pixels ``(u, v)``, scaled so ``c``
        is the forward component of a unit step along the optical axis (not normalised)."""
        a = (np.asarray(u, np.float64) - self.cx) / self.fx
        b = (np.asarray(v, np.float64) - self.cy) / self.fy
        s, c = math.sin(self.pitch_rad), math.cos(self.pitch_rad)
        return a, b * c + s, c - b * s

    def project(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels ``(u, v)`` of ego-frame points (``Z`` forward > 0); points behind the camera give NaN."""
        X, Y, Z = (np.asarray(t, np.float64) for t in (X, Y, Z))
        s, c = math.sin(self.pitch_rad), math.cos(self.pitch_rad)
        zc = Y * s + Z * c  # depth along the optical axis
        yc = Y * c - Z * s
        with np.errstate(divide="ignore", invalid="ignore"):
            ok = zc > 1e-6
            u = np.where(ok, self.cx + self.fx * X / zc, np.nan)
            v = np.where(ok, self.cy + self.fy * yc / zc, np.nan)
        return u, v

    def to_dict(self) -> dict:
        return {"fx": round(self.fx, 3), "fy": round(self.fy, 3), "cx": round(self.cx, 3), "cy": round(self.cy, 3),
                "size": [self.width, self.height], "height_m": self.height_m,
                "pitch_deg": round(math.degrees(self.pitch_rad), 4), "horizon_row": round(self.horizon_row, 2),
                "source": self.source}


def camera_from_config(cfg, frame_size: tuple[int, int] | None = None) -> CameraModel:
    """Build the model of a :class:`~clearway.config.CameraConfig` for frames of ``frame_size``.

    Intrinsics: ``calibration`` (left camera; a KITTI object file has no image size: ``image_size``
    is used when set, else the frame is assumed to be at the calibrated size when its centre lies
    within 10 % of the principal point, else a width of ``2 cx + 1`` with the frame's aspect is
    assumed and noted),
    else ``focal_px``, else ``hfov_deg``. The horizon: ``horizon_row`` > ``horizon_y`` > ``pitch_deg``.
    Raises :class:`ConfigError` naming the key for a missing or impossible model.
    """
    notes: list[str] = []
    fw, fh = frame_size if frame_size is not None else (cfg.image_size or (None, None))
    if cfg.calibration:
        from ..stereo.calibration import load_calibration

        cal = load_calibration(cfg.calibration)
        K = cal.K1 if cal.rectified else cal.rectification()["P1"]
        fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
        if cfg.image_size is not None:
            size = tuple(cfg.image_size)
        elif cal.size_known:
            size = cal.image_size
        elif fw is not None and abs((fw - 1) / 2 - cx) < 0.1 * fw and abs((fh - 1) / 2 - cy) < 0.15 * fh:
            size = (fw, fh)
        else:  # square pixels: the frame's aspect, the width that centres the principal point
            width = round(2 * cx + 1)
            size = (width, round(width * fh / fw) if fw else round(2 * cy + 1))
            notes.append(f"calibration has no image size; assumed {size[0]}x{size[1]} from the principal point "
                         "and the frame's aspect (set camera.image_size)")
        model = CameraModel(fx, fy, cx, cy, int(size[0]), int(size[1]), cfg.height_m,
                            math.radians(cfg.pitch_deg), cfg.lateral_offset_m, source=str(cfg.calibration),
                            notes=tuple(notes))
    else:
        size = tuple(cfg.image_size) if cfg.image_size is not None else (fw, fh)
        if size[0] is None:
            raise ConfigError("camera needs an image size: set camera.image_size or pass the frame size")
        if cfg.focal_px is not None:
            f = float(cfg.focal_px)
            model = CameraModel(f, f, (size[0] - 1) / 2, (size[1] - 1) / 2, int(size[0]), int(size[1]),
                                cfg.height_m, math.radians(cfg.pitch_deg), cfg.lateral_offset_m,
                                source=f"camera.focal_px={f:g}")
        elif cfg.hfov_deg is not None:
            model = CameraModel.from_fov(cfg.hfov_deg, int(size[0]), int(size[1]), cfg.height_m,
                                         math.radians(cfg.pitch_deg), lateral_offset_m=cfg.lateral_offset_m)
        else:
            raise ConfigError("camera.enabled needs intrinsics: set camera.calibration, camera.focal_px or "
                              "camera.hfov_deg")
    if cfg.horizon_row is not None:
        model = model.with_horizon(cfg.horizon_row * model.height / (cfg.image_size[1] if cfg.image_size else
                                                                     model.height))
    elif cfg.horizon_y is not None:
        model = model.with_horizon(cfg.horizon_y * model.height)
    if not 0 < model.horizon_row < model.height:
        key = "camera.horizon_row" if cfg.horizon_row is not None else "camera.pitch_deg"
        raise ConfigError(f"{key}: the horizon (row {model.horizon_row:.1f}) is outside the image "
                          f"(0..{model.height}); a camera looking this far up or down sees no usable ground line")
    if frame_size is not None:
        model = model.scaled(*frame_size)
    return model
