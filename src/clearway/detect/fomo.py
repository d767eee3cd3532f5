"""FOMO (Edge Impulse "Faster Objects, More Objects") centroid detector, int8 TFLite.

Output ``[1, h, w, C]``: per-cell softmax over ``C`` classes, class 0 = background. Each cell
covers ``input / h`` model pixels (8x8 for 96x96 -> 12x12). The whole frame is resized to the
model input (no crop), so the ``score_map`` (max non-background probability per cell,
``h x w`` float32, row-major, row 0 at the top) covers the whole frame.
Detections: 8-connected groups of cells whose class probability exceeds ``conf``; the
centroid is the probability-weighted mean of their cell centres; the box is one cell
(in source pixels) around it; confidence is the group's peak probability.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from ..errors import ModelError
from ..runtime import Session
from ..types import Detections
from .base import Detector, DetectorOptions, Prepared, input_layout


class FomoDetector(Detector):
    family = "fomo"
    dense = True

    def __init__(self, session: Session, names: Mapping[int, str], options: DetectorOptions | None = None):
        self.layout, h, w = input_layout(session.inputs[0])
        self.input_hw = (h or 96, w or 96)
        out = session.outputs[0].shape
        if len(out) != 4:
            raise ModelError(f"{session.path.name}: FOMO output must be [1,h,w,C], got {list(out)}")
        self.grid_hw, self.num_classes = (out[1], out[2]), out[3]
        names = {k: v for k, v in names.items() if k != 0} or {i: f"class_{i}" for i in range(1, out[3])}
        super().__init__(session, names, options)
        self.class_maps: np.ndarray | None = None

    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        image = self.prepare_image(image_bgr)
        small = cv2.resize(image, self.input_hw[::-1], interpolation=cv2.INTER_AREA)
        rgb = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
        return Prepared([self.image_tensor(rgb)], image.shape[:2])

    def decode(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        probs = np.asarray(outputs[0][0], np.float32)  # h x w x C
        self.class_maps = probs
        self.score_map = probs[..., 1:].max(-1) if probs.shape[-1] > 1 else probs[..., 0]
        gh, gw = probs.shape[:2]
        H, W = prepared.src_hw
        cw, ch = W / gw, H / gh
        boxes, scores, classes = [], [], []
        for c, gx, gy, peak in blobs(probs, self.options.conf):
            cx, cy = gx * cw, gy * ch
            boxes.append([cx - cw / 2, cy - ch / 2, cx + cw / 2, cy + ch / 2])
            scores.append(peak)
            classes.append(c + 1)
        if not boxes:
            return Detections.empty(self.model_names)
        xyxy = np.clip(np.array(boxes, np.float32), 0, [W, H, W, H])
        return Detections(xyxy, scores, classes, self.model_names)


def blobs(prob: np.ndarray, conf: float) -> list[tuple[int, float, float, float]]:
    """``(class, cx, cy, peak)`` per 8-connected group of cells with ``p >= conf``: the FOMO decoder's rule,
    shared with training metrics. ``prob``: ``h x w x C`` softmax with channel 0 the background, so
    ``class`` 0 is channel 1; the centroid is in cell units (probability-weighted mean of cell centres)."""
    out = []
    for c in range(1, prob.shape[-1]):
        p = prob[..., c]
        mask = (p >= conf).astype(np.uint8)
        if not mask.any():
            continue
        n, lab = cv2.connectedComponents(mask, connectivity=8)
        for k in range(1, n):
            rr, cc = np.nonzero(lab == k)
            w = p[rr, cc]
            out.append((c - 1, float(((cc + 0.5) * w).sum() / w.sum()), float(((rr + 0.5) * w).sum() / w.sum()),
                        float(w.max())))
    return out
