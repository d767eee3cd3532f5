"""Optional backend: Ultralytics ``.pt`` checkpoints through the ``ultralytics`` package.

``ultralytics`` (AGPL-3.0, pulls in torch) is imported only here, through
``require("ultralytics", "ultralytics")``. Letterboxing, decoding and NMS are Ultralytics'
own; clearway's options (conf, allow-list, remap, dilation, grayscale) still apply.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import require
from ..types import Detections
from .base import Detector, DetectorOptions, Prepared


class UltralyticsDetector(Detector):
    family = "ultralytics"

    def __init__(self, path: Path, options: DetectorOptions | None = None, labels: Any = None):
        ultralytics = require("ultralytics", "ultralytics", "loading .pt models")
        self.path = Path(path)
        self.model = ultralytics.YOLO(str(path))
        names = {int(k): str(v) for k, v in dict(self.model.names).items()}
        if isinstance(labels, dict):
            names = {int(k): str(v) for k, v in labels.items()}
        elif isinstance(labels, (list, tuple)):
            names = dict(enumerate(map(str, labels)))
        elif labels:
            from ..models.labels import load_labels

            names = dict(enumerate(load_labels(labels)))
        super().__init__(None, names, options)
        size = self.options.input_size
        self.imgsz = 640 if size is None else size

    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        image = self.prepare_image(image_bgr)
        return Prepared([image], image.shape[:2])

    def infer(self, inputs: list[np.ndarray]) -> list[Any]:
        o = self.options
        return list(self.model.predict(inputs[0], conf=o.conf, iou=o.iou, max_det=o.max_det, imgsz=self.imgsz,
                                       verbose=False))

    def decode(self, outputs: list[Any], prepared: Prepared) -> Detections:
        boxes = outputs[0].boxes
        return Detections(boxes.xyxy.cpu().numpy(), boxes.conf.cpu().numpy(), boxes.cls.cpu().numpy().astype(np.int64),
                          self.model_names)

    def describe(self) -> str:
        return f"ultralytics detector {self.path.name}, {len(self.model_names)} classes"
