"""YOLOv8 / YOLO11 / YOLOv5u detectors (one anchor-free head), ONNX or TFLite, float or int8.

Head layouts handled:

* ``[1, 4 + nc, N]`` or ``[1, N, 4 + nc]``: rows ``cx, cy, w, h`` then per-class scores
  (sigmoid applied, no objectness). Boxes are either pixels of the model input (ONNX
  exports) or normalised to ``0-1`` of it (TFLite exports); which one is detected from the
  first output: the candidate centres span the whole input, so their maximum is ``> 2`` for
  pixel heads and ``<= ~1`` for normalised ones.
* ``[1, K, 6]``: exports with NMS built in (``nms=True`` / end-to-end): ``x1, y1, x2, y2,
  score, class`` per row, pixels or normalised (same rule on the corner coordinates).

Input: letterbox to the model size (pad 114, centred), RGB, ``/255``.

8-bit models (full-integer TFLite): the input gets its stored values straight from the pixels
(``(rgb ^ 0x80).view(int8)`` for scale 1/255, zero point -128; see
:func:`clearway.runtime.pixel_quantizer`), and a per-tensor quantised head is decoded on its
stored codes (:func:`decode_yolo_stored`): the class scores are thresholded as codes and only
the surviving candidates' scores and boxes are dequantised. Both give the detections of the
general float path exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial

import cv2
import numpy as np

from ..errors import ModelError
from ..runtime import Session, TensorSpec, code_values, dequantize
from ..types import Detections
from . import letterbox as lbx
from .base import Detector, DetectorOptions, Prepared, input_layout
from .nms import decode_yolo, nms_candidates, select_candidates


def head_layout(shape: tuple[int, ...]) -> tuple[str, int]:
    """``("channels_first"|"channels_last"|"nms", channels)`` of a 3-D YOLO output shape."""
    if len(shape) != 3:
        raise ModelError(f"YOLO output must be 3-D, got {list(shape)}")
    a, b = shape[1], shape[2]
    if b == 6 and (a < 0 or a <= 1000):
        return "nms", 6
    if a > 0 and (b < 0 or a < b):
        return "channels_first", a
    if b > 0:
        return "channels_last", b
    raise ModelError(f"cannot tell the YOLO head layout of {list(shape)}")


def decode_yolo_stored(pred: np.ndarray, spec: TensorSpec, conf: float, iou: float, max_det: int,
                       box_scale: float | tuple[float, float] = 1.0, multi_label: bool = False,
                       agnostic: bool = False, max_candidates: int = 30000
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~clearway.detect.nms.decode_yolo` of a quantised head given as stored codes ``(4 + nc, N)``.

    The same result as ``decode_yolo(dequantize(pred, spec), ...)``: a score passes ``> conf``
    exactly when its code does (the real value of each code is compared once, as the float path
    compares it), the best class of a code is that of its real value (values grow strictly with
    the code), and only the candidates' scores and boxes are dequantised. Heads whose codes do
    not order their values (:func:`~clearway.runtime.code_values` is ``None``) take the float path.
    """
    values = code_values(spec)
    if values is None:
        return decode_yolo(dequantize(pred, spec), conf, iou, max_det, box_scale, multi_label, agnostic,
                           max_candidates)
    lowest = int(np.iinfo(spec.dtype).min)
    passing = np.flatnonzero(values > conf)
    if len(passing) == 0:
        return np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64)
    cls = pred[4:]
    first = int(passing[0]) + lowest  # the smallest code whose value is > conf
    if first == lowest:  # every code passes: compare in a wider type ("> lowest - 1")
        cls = cls.astype(np.int16)
    ci, ai, codes = select_candidates(cls, first - 1, multi_label)
    scores = dequantize(codes.astype(spec.dtype), spec)
    boxes = dequantize(pred[:4, ai], spec)
    return nms_candidates(boxes, ci, np.arange(len(ai)), scores, iou, max_det, box_scale, agnostic, max_candidates)


class YoloDetector(Detector):
    family = "yolo"

    def __init__(self, session: Session, names: Mapping[int, str], options: DetectorOptions | None = None):
        if len(session.inputs) != 1 or len(session.outputs) != 1:
            raise ModelError(f"{session.path.name}: a YOLO model has one input and one output")
        options = options or DetectorOptions()
        self.layout, h, w = input_layout(session.inputs[0])
        size = options.input_size
        if size is not None:
            sh, sw = (size, size) if isinstance(size, int) else size
            if (h and h != sh) or (w and w != sw):
                raise ModelError(f"{session.path.name} has a fixed input {h}x{w}; input_size={size} is not possible")
            h, w = sh, sw
            if hasattr(session, "resize_input") and -1 in session.inputs[0].shape:
                shape = (1, 3, h, w) if self.layout == "nchw" else (1, h, w, 3)
                session.resize_input(0, shape)
        self.input_hw = (h or 640, w or 640)
        self.head, channels = head_layout(session.outputs[0].shape)
        if self.head != "nms" and channels > 0:
            nc = channels - 4
            if names and len(names) != nc:
                names = {i: names.get(i, f"class_{i}") for i in range(nc)}
        super().__init__(session, names, options)
        self.normalised: bool | None = None
        self.stored_outputs = self.head != "nms" and code_values(session.outputs[0]) is not None

    def preprocess(self, image_bgr: np.ndarray) -> Prepared:
        image = self.prepare_image(image_bgr)
        padded, geom = lbx.letterbox(image, self.input_hw, center=True)
        rgb = cv2.cvtColor(padded, cv2.COLOR_BGR2RGB)
        return Prepared([self.image_tensor(rgb)], image.shape[:2], geom)

    def decode(self, outputs: list[np.ndarray], prepared: Prepared) -> Detections:
        out = outputs[0][0]
        h, w = self.input_hw
        opts = self.options
        if self.head == "nms":
            if self.normalised is None:
                self.normalised = bool(len(out) == 0 or np.abs(out[:, :4]).max() <= 2.0)
            rows = out[out[:, 4] >= opts.conf]
            xyxy = rows[:, :4] * (np.array([w, h, w, h], np.float32) if self.normalised else 1.0)
            scores, cls = rows[:, 4], rows[:, 5].astype(np.int64)
        else:
            pred = out if self.head == "channels_first" else out.T
            spec = self.session.outputs[0]
            stored = np.issubdtype(pred.dtype, np.integer) and spec.quantized
            if self.normalised is None:
                span = dequantize(np.array([pred[0:2].min(), pred[0:2].max()]), spec) if stored else pred[0:2]
                self.normalised = bool(np.abs(span).max() <= 2.0)
            scale = (w, h) if self.normalised else 1.0
            decode = partial(decode_yolo_stored, spec=spec) if stored else decode_yolo
            xyxy, scores, cls = decode(pred, conf=opts.conf, iou=opts.iou, max_det=opts.max_det, box_scale=scale,
                                       multi_label=opts.multi_label)
        return Detections(lbx.to_source(xyxy, prepared.geometry), scores, cls, self.model_names)
