"""ONNX float -> ONNX int8 by ONNX Runtime static quantisation (QDQ, per-channel weights).

Calibration: ``n`` images of a dataset split, each prepared by the clearway detector of the float
model itself (letterbox / resize, colour order, scale), so the int8 model is calibrated on exactly
what it will see. ``quant_pre_process`` (shape inference, graph optimisation) runs first, as ONNX
Runtime recommends. Activations uint8 (asymmetric), weights int8 per output channel (the U8S8 form
ONNX Runtime's x86-64 kernels are fastest with).

The post-processing tail -- every node after the last convolution on each path (Ultralytics'
box decoding, sigmoid and concat of boxes with class scores; FOMO's softmax and transpose) -- stays
float by default: boxes in pixels and probabilities in 0..1 share no useful scale, and one int8 scale
over a concat of both costs several mAP points. ``exclude_tail=False`` quantises everything.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError, require

CALIBRATION_METHODS = ("minmax", "entropy", "percentile")


def tail_nodes(model) -> list[str]:
    """Names of the nodes from which no Conv / ConvTranspose / Gemm / MatMul is reachable downstream (the
    post-processing tail), excluding those compute nodes themselves."""
    compute = {"Conv", "ConvTranspose", "Gemm", "MatMul"}
    nodes = list(model.graph.node)
    consumers: dict[str, list[int]] = {}
    for i, n in enumerate(nodes):
        for t in n.input:
            consumers.setdefault(t, []).append(i)
    reaches = [False] * len(nodes)
    # nodes are topologically sorted in a valid ONNX graph: walk backwards
    for i in range(len(nodes) - 1, -1, -1):
        n = nodes[i]
        reaches[i] = any(nodes[j].op_type in compute or reaches[j] for t in n.output for j in consumers.get(t, []))
    return [n.name for i, n in enumerate(nodes) if not reaches[i] and n.op_type not in compute and n.name]


def calibration_images(images: Sequence[Path], n: int, seed: int = 0) -> list[Path]:
    """``n`` images picked evenly (seeded shuffle) from ``images``."""
    if not images:
        raise InputError("no calibration image")
    order = np.random.default_rng(seed).permutation(len(images))[: max(1, n)]
    return [images[i] for i in sorted(order)]


class _Reader:
    """``CalibrationDataReader`` over detector-prepared tensors."""

    def __init__(self, feeds: list[dict[str, np.ndarray]]):
        self._it: Iterator[dict[str, np.ndarray]] = iter(feeds)

    def get_next(self):
        return next(self._it, None)


def prepared_inputs(float_model: Path, images: Sequence[Path]) -> list[dict[str, np.ndarray]]:
    """Input feeds of the float model for ``images``, prepared by its own clearway detector."""
    from ..detect.factory import load_detector

    det = load_detector(float_model)
    name = det.session.inputs[0].name
    feeds = []
    for p in images:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"calibration image {p} is unreadable")
        feeds.append({name: det.preprocess(img).inputs[0]})
    return feeds


def quantize_int8(float_model: str | Path, out: str | Path, images: Sequence[Path], n: int = 100, *,
                  method: str = "minmax", exclude_tail: bool = True, seed: int = 0) -> Path:
    """Write the int8 QDQ model; returns its path. ONNX metadata (class names) is carried over."""
    ort_q = require("onnxruntime.quantization", "dev", "int8 quantisation")
    onnx = require("onnx", "dev", "int8 quantisation")
    from onnxruntime.quantization.shape_inference import quant_pre_process

    src, dst = Path(float_model), Path(out)
    if method not in CALIBRATION_METHODS:
        raise InputError(f"calibration method '{method}' must be one of {', '.join(CALIBRATION_METHODS)}")
    feeds = prepared_inputs(src, calibration_images(list(images), n, seed))
    methods = {"minmax": ort_q.CalibrationMethod.MinMax, "entropy": ort_q.CalibrationMethod.Entropy,
               "percentile": ort_q.CalibrationMethod.Percentile}
    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
        model = onnx.load(str(pre))
        exclude = tail_nodes(model) if exclude_tail else []
        dst.parent.mkdir(parents=True, exist_ok=True)
        ort_q.quantize_static(str(pre), str(dst), _Reader(feeds), quant_format=ort_q.QuantFormat.QDQ,
                              per_channel=True, activation_type=ort_q.QuantType.QUInt8,
                              weight_type=ort_q.QuantType.QInt8, calibrate_method=methods[method],
                              nodes_to_exclude=exclude, extra_options={"CalibTensorRangeSymmetric": False})
    # carry the metadata (class names, imgsz) over: the factory reads labels from it
    q = onnx.load(str(dst))
    have = {p.key for p in q.metadata_props}
    for p in onnx.load(str(src)).metadata_props:
        if p.key not in have:
            q.metadata_props.add(key=p.key, value=p.value)
    onnx.save(q, str(dst))
    return dst
