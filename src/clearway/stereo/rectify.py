"""Getting a rectified stereo pair: rectification maps (cached), side-by-side split, rectified-pair check.

A pair is *rectified* when a scene point appears on the same image row in both views; SGBM only
searches along rows. Inputs handled here: an already rectified pair (passed through), an unrectified
pair plus a :class:`~clearway.stereo.calibration.StereoCalibration` (remapped with
``cv2.initUndistortRectifyMap`` maps built once per image size), and one side-by-side frame.
"""

from __future__ import annotations

import numpy as np

from ..config import StereoConfig, field_default
from ..errors import InputError
from ..types import validate_image
from .calibration import StereoCalibration


def split_side_by_side(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split one ``H x 2W`` side-by-side frame into ``(left, right)`` halves."""
    frame = validate_image(frame, "side-by-side frame")
    w = frame.shape[1]
    if w % 2:
        raise InputError(f"side-by-side frame must have an even width, got {w}")
    return frame[:, : w // 2], frame[:, w // 2:]


def check_pair(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate both images and that they have the same size (:class:`InputError` otherwise)."""
    left = validate_image(left, "left image")
    right = validate_image(right, "right image")
    if left.shape != right.shape:
        raise InputError(f"left and right images differ in size: {left.shape[1]}x{left.shape[0]} vs "
                         f"{right.shape[1]}x{right.shape[0]}")
    return left, right


def row_offsets(left: np.ndarray, right: np.ndarray, max_features: int = 1500) -> np.ndarray:
    """Vertical offsets ``y_right - y_left`` (px) of ORB feature matches (cross-checked, RANSAC-free)."""
    import cv2

    left, right = check_pair(left, right)
    g1 = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY) if left.ndim == 3 else left
    g2 = cv2.cvtColor(right, cv2.COLOR_BGR2GRAY) if right.ndim == 3 else right
    orb = cv2.ORB_create(nfeatures=max_features)
    k1, d1 = orb.detectAndCompute(g1, None)
    k2, d2 = orb.detectAndCompute(g2, None)
    if d1 is None or d2 is None or len(k1) < 8 or len(k2) < 8:
        return np.zeros(0, np.float32)
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
    good = [m for m in matches if m.distance < 50]
    if not good:
        return np.zeros(0, np.float32)
    p1 = np.array([k1[m.queryIdx].pt for m in good], np.float32)
    p2 = np.array([k2[m.trainIdx].pt for m in good], np.float32)
    return p2[:, 1] - p1[:, 1]


def check_rectified(left: np.ndarray, right: np.ndarray,
                    max_row_offset_px: float = field_default(StereoConfig, "max_row_offset_px"),
                    min_matches: int = 20) -> float:
    """Median ``|dy|`` of feature matches; raise :class:`InputError` when the pair is clearly not rectified.

    A rectified pair has a median ``|dy|`` well under 1 px (the shared fixtures: 0.1-0.4 px). Pairs with
    too few matches (textureless) pass with ``NaN``: there is nothing to judge.
    """
    dy = row_offsets(left, right)
    if dy.size < min_matches:
        return float("nan")
    med = float(np.median(np.abs(dy)))
    if med > max_row_offset_px:
        raise InputError(f"stereo pair is not rectified: matched features differ by a median of {med:.1f} px "
                         f"in row (limit {max_row_offset_px} px); rectify it (stereo.rectified=false with a "
                         f"calibration) or check that the two images belong together")
    return med


class Rectifier:
    """Remaps unrectified pairs with maps from ``cv2.initUndistortRectifyMap``, built once and cached.

    The rectified left camera has ``P1`` of :meth:`StereoCalibration.rectification`; use
    :attr:`rectified_calibration` for focal length and baseline after rectification.
    """

    def __init__(self, calib: StereoCalibration):
        self.calib = calib
        self._maps: tuple[np.ndarray, ...] | None = None

    def _build(self) -> tuple[np.ndarray, ...]:
        import cv2

        c = self.calib
        r = c.rectification()
        m1 = cv2.initUndistortRectifyMap(c.K1, c.D1, r["R1"], r["P1"], c.image_size, cv2.CV_16SC2)
        m2 = cv2.initUndistortRectifyMap(c.K2, c.D2, r["R2"], r["P2"], c.image_size, cv2.CV_16SC2)
        return (*m1, *m2)

    @property
    def rectified_calibration(self) -> StereoCalibration:
        """The calibration of the rectified pair (``rectified=True``)."""
        from .calibration import rectified_calibration

        r = self.calib.rectification()
        P1, P2 = r["P1"], r["P2"]
        f = float(P1[0, 0])
        return rectified_calibration(f, float(-P2[0, 3] / f), self.calib.image_size, float(P1[0, 2]),
                                     float(P1[1, 2]), float(P2[0, 2] - P1[0, 2]),
                                     source=f"{self.calib.source} (rectified)")

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        left, right = check_pair(left, right)
        self.calib.check_frame(left.shape[1], left.shape[0])
        if self.calib.rectified:
            return left, right
        if self._maps is None:
            self._maps = self._build()
        m1x, m1y, m2x, m2y = self._maps
        return (cv2.remap(left, m1x, m1y, cv2.INTER_LINEAR), cv2.remap(right, m2x, m2y, cv2.INTER_LINEAR))
