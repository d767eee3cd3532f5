"""Stereo calibration from chessboard image pairs (OpenCV ``findChessboardCorners`` + ``stereoCalibrate``).

``pattern`` is the number of **inner** corners ``(columns, rows)``; ``square_m`` the square size in
metres, so the translation ``T`` (and the baseline) come out in metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError, InputError
from .calibration import StereoCalibration


@dataclass
class ChessboardResult:
    """A stereo calibration and how well it fits.

    Attributes:
        calibration: the rig (``T`` in metres).
        rms_px: RMS reprojection error of ``cv2.stereoCalibrate``, pixels.
        used_pairs: indices of the pairs where the board was found in both images.
    """

    calibration: StereoCalibration
    rms_px: float
    used_pairs: list[int]


def find_corners(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners ``(N, 1, 2)`` float32, or ``None`` when the board is not found."""
    import cv2

    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    ok, corners = cv2.findChessboardCorners(gray, pattern,
                                            cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    return cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), crit)


def board_points(pattern: tuple[int, int], square_m: float) -> np.ndarray:
    """``(N, 3)`` float32 board corners on the z = 0 plane, metres, in ``findChessboardCorners`` order."""
    cols, rows = pattern
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
    return np.hstack([grid * square_m, np.zeros((len(grid), 1), np.float32)])


def calibrate_stereo(lefts: Sequence[np.ndarray], rights: Sequence[np.ndarray], pattern: tuple[int, int],
                     square_m: float, min_pairs: int = 5, fix_k3: bool = True) -> ChessboardResult:
    """Calibrate each camera, then the pair; raises :class:`CalibrationError` with fewer than ``min_pairs``."""
    import cv2

    if len(lefts) != len(rights):
        raise InputError(f"{len(lefts)} left images but {len(rights)} right images")
    if not square_m > 0:
        raise InputError(f"square size must be positive, got {square_m}")
    size = None
    obj, p1, p2, used = [], [], [], []
    objp = board_points(pattern, square_m)
    for i, (left, right) in enumerate(zip(lefts, rights)):
        if left.shape[:2] != right.shape[:2]:
            raise InputError(f"pair {i}: left {left.shape[1]}x{left.shape[0]} and right "
                             f"{right.shape[1]}x{right.shape[0]} differ in size")
        if size is None:
            size = (left.shape[1], left.shape[0])
        elif size != (left.shape[1], left.shape[0]):
            raise InputError(f"pair {i} has size {left.shape[1]}x{left.shape[0]}, the first pair {size}")
        c1 = find_corners(left, pattern)
        c2 = find_corners(right, pattern) if c1 is not None else None
        if c1 is None or c2 is None:
            continue
        obj.append(objp)
        p1.append(c1)
        p2.append(c2)
        used.append(i)
    if len(used) < min_pairs:
        raise CalibrationError(f"the {pattern[0]}x{pattern[1]} chessboard was found in both images of only "
                               f"{len(used)} of {len(lefts)} pairs; need at least {min_pairs}")
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    _, K1, D1, _, _ = cv2.calibrateCamera(obj, p1, size, None, None, flags=flags)
    _, K2, D2, _, _ = cv2.calibrateCamera(obj, p2, size, None, None, flags=flags)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-6)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        obj, p1, p2, K1, D1, K2, D2, size, criteria=crit, flags=cv2.CALIB_USE_INTRINSIC_GUESS | flags)
    calib = StereoCalibration(K1, D1, K2, D2, R, T.reshape(-1), size, rectified=False,
                              source=f"chessboard calibration ({len(used)} pairs)")
    return ChessboardResult(calib, float(rms), used)
