"""Letterbox resize (keep aspect ratio, pad with a constant) and its exact inverse.

Conventions: sizes are ``(height, width)`` in pixels; coordinates are continuous pixel
coordinates (``x`` right, ``y`` down, origin at the top-left corner of the top-left pixel).
The resized content occupies ``[left, left + new_w) x [top, top + new_h)`` of the model input
and is scaled by ``sx = new_w / src_w``, ``sy = new_h / src_h`` (equal up to rounding), so the
inverse ``x_src = (x - left) / sx`` maps model-input pixels back to source pixels exactly.
Centred padding follows Ultralytics' ``LetterBox`` (``round(d - 0.1)`` before,
``round(d + 0.1)`` after); top-left padding follows YOLOX (all padding right/bottom).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

PAD_VALUE = 114


@dataclass(frozen=True)
class Letterbox:
    """Geometry of one letterbox: source size, model input size, scale and offsets (pixels)."""

    src_h: int
    src_w: int
    dst_h: int
    dst_w: int
    new_h: int
    new_w: int
    top: int
    left: int

    @property
    def sx(self) -> float:
        return self.new_w / self.src_w

    @property
    def sy(self) -> float:
        return self.new_h / self.src_h

    @property
    def gain(self) -> float:
        """The nominal scale ``min(dst_h / src_h, dst_w / src_w)``."""
        return min(self.dst_h / self.src_h, self.dst_w / self.src_w)


def plan(src_hw: tuple[int, int], dst_hw: tuple[int, int], center: bool = True) -> Letterbox:
    """Compute the letterbox geometry for a ``src_hw`` image into a ``dst_hw`` model input."""
    sh, sw = int(src_hw[0]), int(src_hw[1])
    dh, dw = int(dst_hw[0]), int(dst_hw[1])
    r = min(dh / sh, dw / sw)
    new_w = min(dw, max(1, round(sw * r)))
    new_h = min(dh, max(1, round(sh * r)))
    if center:
        top = round((dh - new_h) / 2 - 0.1)
        left = round((dw - new_w) / 2 - 0.1)
    else:
        top = left = 0
    return Letterbox(sh, sw, dh, dw, new_h, new_w, max(top, 0), max(left, 0))


def letterbox(image: np.ndarray, dst_hw: tuple[int, int], center: bool = True, pad_value: int = PAD_VALUE,
              interpolation: int = cv2.INTER_LINEAR) -> tuple[np.ndarray, Letterbox]:
    """Resize ``image`` into ``dst_hw`` keeping its aspect ratio, padding with ``pad_value``.

    Returns the padded image (same dtype and channel count) and its :class:`Letterbox`.
    """
    lb = plan(image.shape[:2], dst_hw, center)
    if (lb.new_h, lb.new_w) != image.shape[:2]:
        resized = cv2.resize(image, (lb.new_w, lb.new_h), interpolation=interpolation)
    else:
        resized = image
    out = np.full((lb.dst_h, lb.dst_w, *image.shape[2:]), pad_value, dtype=image.dtype)
    out[lb.top:lb.top + lb.new_h, lb.left:lb.left + lb.new_w] = resized.reshape(lb.new_h, lb.new_w, *image.shape[2:])
    return out, lb


def to_source(xyxy: np.ndarray, lb: Letterbox, clip: bool = True) -> np.ndarray:
    """Map ``(N, 4)`` boxes in model-input pixels back to source-image pixels (float32)."""
    b = np.asarray(xyxy, np.float32).reshape(-1, 4).copy()
    b[:, [0, 2]] = (b[:, [0, 2]] - lb.left) / lb.sx
    b[:, [1, 3]] = (b[:, [1, 3]] - lb.top) / lb.sy
    if clip:
        b[:, [0, 2]] = b[:, [0, 2]].clip(0, lb.src_w)
        b[:, [1, 3]] = b[:, [1, 3]].clip(0, lb.src_h)
    return b


def to_input(xyxy: np.ndarray, lb: Letterbox) -> np.ndarray:
    """Map ``(N, 4)`` source-image boxes into model-input pixels (the forward mapping)."""
    b = np.asarray(xyxy, np.float32).reshape(-1, 4).copy()
    b[:, [0, 2]] = b[:, [0, 2]] * lb.sx + lb.left
    b[:, [1, 3]] = b[:, [1, 3]] * lb.sy + lb.top
    return b
