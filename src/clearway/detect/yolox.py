"""YOLOX (Megvii) with the raw head exported (no decode in the graph), ONNX float.

Input: letterbox with ``r = min(H / h, W / w)``, image at the **top-left**, pad 114,
**BGR 0-255** (no normalisation), NCHW.
Output ``[1, N, 5 + nc]`` with ``N = sum((H/s) * (W/s))`` for strides 8, 16, 32 (x fastest).
Decode: ``xy = (o[0:2] + grid) * stride``, ``wh = exp(o[2:4]) * stride``; score
``obj * cls`` (both sigmoid applied); boxes divided by ``r``; per-class NMS.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import ModelError
from ..runtime import Session
from ..types import Detections
from . import letterbox as lbx
from .base import Detector, DetectorOptions, Prepared, input_layout, to_float_image
from .nms import nms

STRIDES = (8, 16, 32)


def yolox_grid(h: int, w: int, strides: tuple[int, ...] = STRIDES) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 2)`` grid cell ``x, y`` and ``(N, 1)`` stride for an ``h x w`` input, x fastest."""
    grids, strs = [], []
    for s in strides:
        gy, gx = np.meshgrid(np.arange(h // s), np.arange(w // s), indexing="ij")
        grids.append(np.stack([gx.ravel(), gy.ravel()], 1))
        strs.append(np.full((grids[-1].shape[0], 1), s))
    return np.concatenate(grids).astype(np.float32), np.concatenate(strs).astype(np.float32)


def anchors_count(h: int, w: int, strides: tuple[int, ...] = STRIDES) -> int:
    return sum((h // s) * (w // s) for s in strides)


class YoloxDetector(Detector):
    family = "yolox"

    def __init__(self, session: Session, names: Mapping[int, str], options: DetectorOptions | None = None):
        self.layout, h, w = input_layout(session.inputs[0])
        self.input_hw = (h or 416, w or 416)
        n = session.outputs[0].shape[1]
        if n > 0 and n != anchors_count(*self.input_hw):
            raise ModelError(f"{session.path.name}: YOLOX output has {n} rows, expected "
                             f"{anchors_count(*self.input_hw)} for a {self.input_hw} input")
        self.grid, self.strides = yolox_grid(*self.input_hw)
        super().__init__(session, names, options)

    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        image = self.prepare_image(image_bgr)
        padded, geom = lbx.letterbox(image, self.input_hw, center=False)
        return Prepared([to_float_image(padded, self.session.inputs[0], self.layout, 1.0)], image.shape[:2], geom)

    def decode(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        o = outputs[0][0]
        cls = o[:, 5:]
        best = cls.max(1)
        score = o[:, 4] * best
        idx = np.nonzero(score > self.options.conf)[0]
        if len(idx) == 0:
            return Detections.empty(self.model_names)
        xy = (o[idx, 0:2] + self.grid[idx]) * self.strides[idx]
        wh = np.exp(o[idx, 2:4]) * self.strides[idx]
        xyxy = np.concatenate([xy - wh / 2, xy + wh / 2], 1)
        scores = score[idx].astype(np.float32)
        classes = cls[idx].argmax(1)
        keep = nms(xyxy, scores, classes, self.options.iou, self.options.max_det)
        return Detections(lbx.to_source(xyxy[keep], prepared.geometry), scores[keep], classes[keep], self.model_names)
