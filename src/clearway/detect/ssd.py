"""SSD-MobileNet with the TFLite ``TFLite_Detection_PostProcess`` op (NMS inside the graph).

Input: plain resize to the model size (no letterbox), RGB. A quantised input is fed the raw
pixels (the real value ``(pixel - zero_point) * scale`` quantises back to the pixel); a float
input gets ``pixel / 127.5 - 1``.
Outputs: boxes ``[1, K, 4]`` as ``ymin, xmin, ymax, xmax`` normalised, class index ``[1, K]``
(float), scores ``[1, K]``, count ``[1]``. Class ``c`` is line ``c + 1`` of the 91-line label
map (line 0 is the ``???`` background), so ``names[c] = labelmap[c + 1]``.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import ModelError
from ..runtime import Session
from ..types import Detections
from .base import Detector, DetectorOptions, Prepared, input_layout


def output_roles(session: Session) -> dict[str, int]:
    """Indices of the ``boxes``, ``classes``, ``scores`` and ``count`` outputs."""
    outs = session.outputs
    if len(outs) != 4:
        raise ModelError(f"{session.path.name}: SSD post-process models have 4 outputs, found {len(outs)}")
    roles: dict[str, int] = {}
    for i, s in enumerate(outs):
        if len(s.shape) == 3 and s.shape[-1] == 4:
            roles["boxes"] = i
        elif len(s.shape) == 1:
            roles["count"] = i
    rest = [i for i in range(4) if i not in roles.values()]
    if len(roles) != 2 or len(rest) != 2:
        raise ModelError(f"{session.path.name}: cannot identify SSD outputs {[s.describe() for s in outs]}")
    by_suffix = {outs[i].name.rsplit(":", 1)[-1]: i for i in rest}
    if "1" in by_suffix and "2" in by_suffix:  # TF1 export order: boxes, classes, scores, count
        roles["classes"], roles["scores"] = by_suffix["1"], by_suffix["2"]
    else:  # TF2 exports come as scores, boxes, count, classes (by position)
        roles["classes"], roles["scores"] = (rest[0], rest[1]) if roles["boxes"] == 0 else (rest[1], rest[0])
    return roles


class SSDDetector(Detector):
    family = "ssd"

    def __init__(self, session: Session, names: dict[int, str], options: DetectorOptions | None = None):
        self.layout, h, w = input_layout(session.inputs[0])
        self.input_hw = (h or 300, w or 300)
        self.roles = output_roles(session)
        super().__init__(session, names, options)

    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        image = self.prepare_image(image_bgr)
        rgb = cv2.cvtColor(cv2.resize(image, self.input_hw[::-1], interpolation=cv2.INTER_LINEAR),
                           cv2.COLOR_BGR2RGB)
        spec = self.session.inputs[0]
        if spec.quantized:
            scale, zp = float(np.ravel(spec.scale)[0]), float(np.ravel(spec.zero_point)[0])
            x = self.image_tensor(rgb, scale, -zp * scale)  # the pixels themselves (exact fast path)
        else:
            x = self.image_tensor(rgb, 1 / 127.5, -1.0)
        return Prepared([x], image.shape[:2])

    def decode(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        r = self.roles
        n = int(np.ravel(outputs[r["count"]])[0])
        boxes = outputs[r["boxes"]][0][:n]
        cls = np.rint(outputs[r["classes"]][0][:n]).astype(np.int64)
        scores = outputs[r["scores"]][0][:n]
        h, w = prepared.src_hw
        xyxy = np.stack([boxes[:, 1] * w, boxes[:, 0] * h, boxes[:, 3] * w, boxes[:, 2] * h], axis=1)
        xyxy = np.clip(xyxy, 0, [w, h, w, h]).astype(np.float32)
        xyxy[:, 2:] = np.maximum(xyxy[:, 2:], xyxy[:, :2])
        return Detections(xyxy, scores, cls, self.model_names)
