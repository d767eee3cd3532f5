"""Dense disparity with OpenCV StereoSGBM, left-right check and optional WLS filtering.

Defaults (measured against plain SGBM in docs/stereo.md): ``MODE_SGBM_3WAY`` on grey
images, ``blockSize = 5``, ``P1 = 8*cn*5^2``, ``P2 = 32*cn*5^2`` (``cn`` = channels matched, 1 for
grey), ``uniquenessRatio = 15``, speckle filter over regions smaller than 0.06 % of the image with
a 2 px range, and a left-right consistency check (1 px). SGBM's own parabolic sub-pixel fit gives
1/16 px disparities. The disparity range is :func:`disparity_range`: the calibration's ``ndisp``
(Middlebury) or ``d_max = f*B/min_distance_m - doffs`` rounded up to 16. Output disparity is in
**left-image pixels at the input resolution** (``x_left - x_right``); pixels SGBM could not match,
the left strip without a full search range, pixels failing the left-right check and (with WLS)
pixels below ``wls_min_confidence`` are ``valid = False`` and never become depth: no hole is
filled, so an occlusion never gets an invented depth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..config import StereoConfig, field_default
from ..errors import CalibrationError, InputError, MissingExtraError
from ..types import Disparity
from .calibration import StereoCalibration
from .rectify import check_pair

_MODES = {"sgbm": "STEREO_SGBM_MODE_SGBM", "3way": "STEREO_SGBM_MODE_SGBM_3WAY", "hh": "STEREO_SGBM_MODE_HH",
          "hh4": "STEREO_SGBM_MODE_HH4"}


def has_ximgproc() -> bool:
    """True when OpenCV's contrib module ``cv2.ximgproc`` (WLS filter) is installed."""
    import cv2

    return hasattr(cv2, "ximgproc")


SPECKLE_SHARE = 6e-4  # speckle_window_size = "auto": a blob under 0.06 % of the image (138 px at 640x360)


def ceil16(x: float) -> int:
    """``x`` rounded up to a multiple of 16 (at least 16)."""
    return int(16 * math.ceil(max(float(x), 16.0) / 16.0 - 1e-9))


def disparity_range(config: StereoConfig, focal_px: float, baseline_m: float, doffs: float = 0.0,
                    ndisp: int | None = None) -> int:
    """Number of disparities to search (a multiple of 16), px at the matched resolution.

    An integer ``config.num_disparities`` is used as it is. ``"auto"``: the calibration's ``ndisp``
    when it states one (Middlebury), else ``d_max = f*B/min_distance_m - doffs`` (the disparity of the
    nearest distance of interest), both rounded up to 16 and capped at ``max_auto_disparities``.
    """
    if config.num_disparities != "auto":
        return int(config.num_disparities)
    d_max = float(ndisp) if ndisp else focal_px * baseline_m / config.min_distance_m - doffs
    return min(ceil16(d_max), int(config.max_auto_disparities))


def speckle_window(config: StereoConfig, width: int, height: int) -> int:
    """Speckle filter region size in pixels (``"auto"`` = 0.06 % of the image, which keeps the same
    physical blob size at every resolution)."""
    if config.speckle_window_size == "auto":
        return max(1, round(SPECKLE_SHARE * width * height))
    return int(config.speckle_window_size)


def sgbm_params(config: StereoConfig, channels: int = 3, scale: float = 1.0, num_disparities: int | None = None,
                image_size: tuple[int, int] | None = None) -> dict[str, Any]:
    """Keyword arguments for ``cv2.StereoSGBM_create`` from the config (P1/P2 default to 8/32*cn*bs^2).

    ``num_disparities`` overrides the config's range (an ``"auto"`` config needs it); ``image_size``
    ``(w, h)`` of the matched images sizes an ``"auto"`` speckle window (640x360 when not given).
    """
    bs = config.block_size
    nd = num_disparities if num_disparities is not None else (
        64 if config.num_disparities == "auto" else int(config.num_disparities))
    w, h = image_size or (640, 360)
    if scale != 1.0:
        nd = max(16, math.ceil(nd * scale / 16.0) * 16)
    return {
        "minDisparity": round(config.min_disparity * scale),
        "numDisparities": nd,
        "blockSize": bs,
        "P1": config.p1 if config.p1 is not None else 8 * channels * bs * bs,
        "P2": config.p2 if config.p2 is not None else 32 * channels * bs * bs,
        "disp12MaxDiff": config.disp12_max_diff,
        "preFilterCap": config.pre_filter_cap,
        "uniquenessRatio": config.uniqueness_ratio,
        "speckleWindowSize": speckle_window(config, w, h),
        "speckleRange": config.speckle_range,
    }


class StereoMatcher:
    """SGBM matcher built once from a :class:`StereoConfig`; :meth:`compute` gives a :class:`Disparity`.

    Args:
        focal_px, baseline_m, doffs: rectified camera geometry stored on the result.
        config: SGBM and filtering settings.
        ndisp: the calibration's stated disparity range (Middlebury), used by ``num_disparities = "auto"``.
    """

    def __init__(self, focal_px: float, baseline_m: float, doffs: float = 0.0, config: StereoConfig | None = None,
                 ndisp: int | None = None):
        if not (focal_px > 0):
            raise CalibrationError(f"focal length must be positive, got {focal_px} px")
        if not (baseline_m > 0):
            raise CalibrationError(f"stereo baseline must be positive, got {baseline_m} m")
        self.focal_px = float(focal_px)
        self.baseline_m = float(baseline_m)
        self.doffs = float(doffs)
        self.config = config or StereoConfig()
        if self.config.wls and not has_ximgproc():
            raise MissingExtraError(
                "stereo.wls needs OpenCV's contrib module (cv2.ximgproc), which is missing: the core "
                "dependency is opencv-contrib-python-headless; reinstall clearway (a plain "
                "opencv-python-headless installed over it hides cv2.ximgproc)")
        self.num_disparities = disparity_range(self.config, self.focal_px, self.baseline_m, self.doffs, ndisp)
        self._matchers: dict[tuple[int, float, int, int], Any] = {}

    def _matcher(self, channels: int, scale: float, width: int, height: int) -> Any:
        import cv2

        key = (channels, scale, width, height)
        if key not in self._matchers:
            m = cv2.StereoSGBM_create(**sgbm_params(self.config, channels, scale, self.num_disparities,
                                                    (width, height)))
            m.setMode(getattr(cv2, _MODES[self.config.mode]))
            self._matchers[key] = m
        return self._matchers[key]

    def raw(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(disparity_px float32, valid bool)`` at the input resolution, before wrapping in a Disparity."""
        import cv2

        left, right = check_pair(left, right)
        cfg = self.config
        if cfg.grayscale and left.ndim == 3:
            left = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY)
            right = cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
        h, w = left.shape[:2]
        s = float(cfg.downscale)
        if s != 1.0:
            size = (max(16, round(w * s)), max(8, round(h * s)))
            left_s = cv2.resize(left, size, interpolation=cv2.INTER_AREA)
            right_s = cv2.resize(right, size, interpolation=cv2.INTER_AREA)
            sx = size[0] / w
        else:
            left_s, right_s, sx = left, right, 1.0
        channels = 1 if left_s.ndim == 2 else 3
        matcher = self._matcher(channels, s, left_s.shape[1], left_s.shape[0])
        min_d = matcher.getMinDisparity()
        nd = matcher.getNumDisparities()
        pad = max(0, min_d + nd) if cfg.pad_left else 0
        lp, rp = left_s, right_s
        if pad:  # black margin: SGBM searches the full range from the first real column on
            lp, rp = (cv2.copyMakeBorder(im, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0) for im in (lp, rp))
        raw = matcher.compute(lp, rp)
        valid = raw > (min_d - 1) * 16
        disp = raw.astype(np.float32) / 16.0
        if cfg.wls:
            disp, valid = self._wls(matcher, lp, rp, raw)
        if pad:
            disp, valid = disp[:, pad:].copy(), valid[:, pad:].copy()
            # a match must land inside the right image (the margin is no scene)
            valid &= np.arange(disp.shape[1], dtype=np.float32)[None, :] - disp >= 0
        else:
            # columns without a full search range cannot be matched reliably
            valid[:, : min_d + nd] = False
        if cfg.lr_check and not cfg.wls:
            valid &= self._lr_consistent(left_s, right_s, disp, cfg.lr_max_diff * sx, cfg.lr_scale)
        disp[~valid] = 0.0
        if cfg.median_filter:
            disp = median_valid(disp, valid, cfg.median_filter)
        if sx != 1.0:
            disp = cv2.resize(disp, (w, h), interpolation=cv2.INTER_NEAREST) / sx
            valid = cv2.resize(valid.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        return disp, valid

    def _lr_consistent(self, left: np.ndarray, right: np.ndarray, disp: np.ndarray, max_diff: float,
                       scale: float) -> np.ndarray:
        """Left-right check: the right-view disparity from SGBM on the mirrored pair, matched at
        ``scale`` of the left pass (``stereo.lr_scale``; 0.5 costs about 1/8 of a full pass and still
        exposes occlusions and mismatches, which are off by several pixels). A left disparity is kept
        when the right disparity at ``x - d`` agrees within ``max_diff`` px (at least ``1/scale``, the
        coarse pass's resolution). The images are padded on the right so every column is checked."""
        import cv2

        h, w = disp.shape
        channels = 1 if left.ndim == 2 else 3
        if scale != 1.0:
            size = (max(16, round(w * scale)), max(8, round(h * scale)))
            left, right = (cv2.resize(im, size, interpolation=cv2.INTER_AREA) for im in (left, right))
        sx = left.shape[1] / w
        m = self._matcher(channels, float(self.config.downscale) * scale, left.shape[1], left.shape[0])
        pad = max(0, m.getMinDisparity() + m.getNumDisparities())
        fl, fr = (cv2.copyMakeBorder(cv2.flip(im, 1), 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
                  for im in (left, right))
        raw_r = cv2.flip(m.compute(fr, fl)[:, pad:], 1)
        # invalid right pixels become -1e4: they never agree with a left disparity
        disp_r = np.where(raw_r > (m.getMinDisparity() - 1) * 16, raw_r.astype(np.float32) / (16.0 * sx),
                          np.float32(-1e4)).astype(np.float32)
        # d_right at x_left - d, looked up in the coarse map (nearest): x_coarse = (x - d) * sx
        xs, ys = self._grid(w, h)
        mapx = (xs - disp) * np.float32(sx)
        dr = cv2.remap(disp_r, mapx, ys * np.float32(sx), cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=-1e4)
        return (mapx >= 0) & (np.abs(disp - dr) <= max(max_diff, 1.0 / sx))

    def _grid(self, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinate maps ``(x, y)`` float32 for ``w x h``, cached."""
        g = getattr(self, "_grids", {})
        if (w, h) not in g:
            g[(w, h)] = tuple(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)))
            self._grids = g
        return g[(w, h)]

    def _wls(self, matcher: Any, left: np.ndarray, right: np.ndarray, raw: np.ndarray) -> tuple[np.ndarray,
                                                                                              np.ndarray]:
        import cv2

        xi = cv2.ximgproc
        right_matcher = xi.createRightMatcher(matcher)
        raw_r = right_matcher.compute(right, left)
        wls = xi.createDisparityWLSFilter(matcher)
        wls.setLambda(self.config.wls_lambda)
        wls.setSigmaColor(self.config.wls_sigma)
        filtered = wls.filter(raw, left, disparity_map_right=raw_r)
        conf = wls.getConfidenceMap() / 255.0  # 0 where the left-right check failed (occlusions), up to 1
        disp = filtered.astype(np.float32) / 16.0
        valid = (filtered > (matcher.getMinDisparity() - 1) * 16) & (conf >= max(self.config.wls_min_confidence,
                                                                                  1e-6))
        return disp, valid

    def compute(self, left: np.ndarray, right: np.ndarray, allow_empty: bool = False) -> Disparity:
        """Disparity of a rectified pair; raises :class:`InputError` when no pixel could be matched."""
        disp, valid = self.raw(left, right)
        out = Disparity(disp, valid, self.focal_px, self.baseline_m, self.doffs, self.num_disparities)
        if not allow_empty:
            require_valid(out)
        return out


def plain_sgbm(left: np.ndarray, right: np.ndarray, num_disparities: int,
               block_size: int = field_default(StereoConfig, "block_size")
               ) -> tuple[np.ndarray, np.ndarray]:
    """The plain OpenCV baseline of docs/stereo.md: ``cv2.StereoSGBM`` MODE_SGBM_3WAY on grey images,
    ``P1 = 8*bs^2``, ``P2 = 32*bs^2``, ``uniquenessRatio 10``, ``speckleWindowSize 100``,
    ``speckleRange 2``, OpenCV defaults otherwise. Returns ``(disparity_px, valid)`` (valid = matched)."""
    import cv2

    grey = [cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) if im.ndim == 3 else im for im in (left, right)]
    bs = int(block_size)
    m = cv2.StereoSGBM_create(0, int(num_disparities), bs, P1=8 * bs * bs, P2=32 * bs * bs, uniquenessRatio=10,
                              speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    raw = m.compute(grey[0], grey[1])
    return raw.astype(np.float32) / 16.0, raw >= 0


def range_probe(left: np.ndarray, right: np.ndarray, num_disparities: int, scale: float = 0.5) -> float:
    """Share of matched pixels whose disparity exceeds ``num_disparities``, from a coarse SGBM pass at
    ``scale`` with twice the range (about 1/4 of a full pass). A scene nearer than the range is
    either lost or matched wrongly inside it; this finds it. Grey or BGR, rectified."""
    import cv2

    grey = [cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) if im.ndim == 3 else im for im in (left, right)]
    h, w = grey[0].shape
    size = (max(32, round(w * scale)), max(16, round(h * scale)))
    sx = size[0] / w
    small = [cv2.resize(g, size, interpolation=cv2.INTER_AREA) for g in grey]
    nd = ceil16(2 * num_disparities * sx)
    pad = nd
    small = [cv2.copyMakeBorder(g, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0) for g in small]
    m = cv2.StereoSGBM_create(0, nd, 5, P1=200, P2=800, uniquenessRatio=15, speckleWindowSize=50, speckleRange=2,
                              mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    raw = m.compute(small[0], small[1])[:, pad:]
    ok = raw >= 0
    if not ok.any():
        return 0.0
    return float((raw[ok] / 16.0 / sx > num_disparities).mean())


def median_valid(disp: np.ndarray, valid: np.ndarray, ksize: int) -> np.ndarray:
    """Median filter of the valid disparities (``ksize`` 3 or 5); invalid pixels stay 0 and are not filled."""
    import cv2

    k = 3 if ksize <= 3 else 5
    out = cv2.medianBlur(np.where(valid, disp, 0).astype(np.float32), k)
    return np.where(valid, out, 0.0).astype(np.float32)


def range_saturation(disparity: Disparity, margin_px: float = 1.0) -> float:
    """Share of valid pixels within ``margin_px`` of the top of the searched range: a scene nearer
    than the range allows piles up there (or is lost); 0 when the range is unknown."""
    nd = disparity.num_disparities
    if not nd or not disparity.valid.any():
        return 0.0
    return float((disparity.values[disparity.valid] >= nd - 1 - margin_px).mean())


def require_valid(disparity: Disparity) -> Disparity:
    """Raise :class:`InputError` when a disparity map has no valid pixel at all."""
    if not disparity.valid.any():
        raise InputError("stereo disparity has no valid pixel: the images are blank or textureless, left and "
                         "right are swapped, or the scene is nearer than num_disparities allows")
    return disparity


def _geometry(calib: Any) -> tuple[float, float, float]:
    if isinstance(calib, StereoCalibration):
        if not calib.rectified:
            from .rectify import Rectifier

            calib = Rectifier(calib).rectified_calibration
        return calib.focal_px, calib.baseline_m, calib.doffs
    if isinstance(calib, Mapping):
        try:
            return float(calib["focal_px"]), float(calib["baseline_m"]), float(calib.get("doffs", 0.0))
        except KeyError as exc:
            raise CalibrationError(f"stereo geometry mapping is missing {exc}") from None
    if isinstance(calib, (tuple, list)) and len(calib) in (2, 3):
        return float(calib[0]), float(calib[1]), float(calib[2]) if len(calib) == 3 else 0.0
    raise CalibrationError(f"expected a StereoCalibration, (focal_px, baseline_m[, doffs]) or a mapping, "
                           f"got {type(calib).__name__}")


def compute_disparity(left: np.ndarray, right: np.ndarray, calib_or_params: Any,
                      config: StereoConfig | None = None, *, rectify: bool | None = None,
                      allow_empty: bool = False) -> Disparity:
    """One-shot disparity of a stereo pair (builds a matcher each call; use :class:`StereoMatcher` in loops).

    ``calib_or_params``: a :class:`StereoCalibration` (an unrectified one rectifies the pair first,
    unless ``rectify=False``), a ``(focal_px, baseline_m[, doffs])`` tuple or a mapping with those keys.
    """
    left, right = check_pair(left, right)
    if isinstance(calib_or_params, StereoCalibration) and (rectify or (rectify is None
                                                                        and not calib_or_params.rectified)):
        from .rectify import Rectifier

        rect = Rectifier(calib_or_params)
        left, right = rect(left, right)
        calib_or_params = rect.rectified_calibration
    f, b, doffs = _geometry(calib_or_params)
    return StereoMatcher(f, b, doffs, config).compute(left, right, allow_empty=allow_empty)
