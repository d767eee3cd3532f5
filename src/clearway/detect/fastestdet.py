"""FastestDet (dog-qiuqiu): single-scale anchor-free grid head, ONNX float.

Input: plain resize (``INTER_AREA``) to the model size, **BGR**, ``/255``, NCHW.
Output ``[1, 5 + nc, gh, gw]`` per cell: ``obj`` (sigmoid applied), centre offsets
``cx = (gx + tanh(o1)) / gw``, ``cy = (gy + tanh(o2)) / gh``, size ``w = sigmoid(o3)``,
``h = sigmoid(o4)`` (normalised to the image), then class probabilities (softmax applied).
Score ``obj**0.6 * max_cls**0.4``; class-agnostic NMS (upstream default threshold 0.65).
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from ..runtime import Session
from ..types import Detections
from .base import Detector, DetectorOptions, Prepared, input_layout, to_float_image
from .nms import nms


class FastestDetDetector(Detector):
    family = "fastestdet"

    def __init__(self, session: Session, names: Mapping[int, str], options: DetectorOptions | None = None):
        self.layout, h, w = input_layout(session.inputs[0])
        self.input_hw = (h or 352, w or 352)
        super().__init__(session, names, options)

    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        image = self.prepare_image(image_bgr)
        small = cv2.resize(image, self.input_hw[::-1], interpolation=cv2.INTER_AREA)
        return Prepared([to_float_image(small, self.session.inputs[0], self.layout)], image.shape[:2])

    def decode(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        o = outputs[0][0]  # C x gh x gw
        _, gh, gw = o.shape
        obj, cls = o[0], o[5:]
        best = cls.max(0)
        score = obj ** 0.6 * best ** 0.4
        gy, gx = np.nonzero(score > self.options.conf)
        if len(gy) == 0:
            return Detections.empty(self.model_names)
        cx = (gx + np.tanh(o[1, gy, gx])) / gw
        cy = (gy + np.tanh(o[2, gy, gx])) / gh
        bw = 1 / (1 + np.exp(-o[3, gy, gx]))
        bh = 1 / (1 + np.exp(-o[4, gy, gx]))
        H, W = prepared.src_hw
        xyxy = np.stack([(cx - bw / 2) * W, (cy - bh / 2) * H, (cx + bw / 2) * W, (cy + bh / 2) * H], 1)
        xyxy = np.clip(xyxy, 0, [W, H, W, H]).astype(np.float32)
        scores = score[gy, gx].astype(np.float32)
        classes = cls[:, gy, gx].argmax(0)
        keep = nms(xyxy, scores, None, self.options.iou, self.options.max_det)
        return Detections(xyxy[keep], scores[keep], classes[keep], self.model_names)
