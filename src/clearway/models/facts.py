"""Model facts: tensors (with quantisation), parameter count, file size and MACs.

* Parameters: ONNX = elements of all initializers; TFLite = elements of all constant tensors
  (op inputs that are neither graph inputs nor produced by an op: weights, biases, quantisation
  tables). Needs the ``onnx`` package for ONNX files (``None`` otherwise).
* MACs (multiply-accumulates) for one inference, counted over the ops that dominate CNNs:
  convolutions (incl. depthwise, integer and transposed), fully connected / MatMul / Gemm.
  Other ops (activations, pooling, resize, adds) are not counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelError


@dataclass
class ModelFacts:
    path: Path
    size_bytes: int
    sha256: str
    backend: str
    inputs: list[str]
    outputs: list[str]
    parameters: int | None = None
    macs: int | None = None
    metadata: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["path"] = str(self.path)
        return d

    def describe(self) -> str:
        lines = [f"{self.path.name} ({self.backend}), {self.size_bytes:,} bytes, sha256 {self.sha256}"]
        lines += [f"  in  {s}" for s in self.inputs] + [f"  out {s}" for s in self.outputs]
        lines.append(f"  parameters: {'unknown' if self.parameters is None else f'{self.parameters:,}'}")
        lines.append(f"  MACs: {'unknown' if self.macs is None else f'{self.macs:,} ({self.macs / 1e9:.2f} G)'}")
        for k in ("description", "version", "license", "imgsz", "task"):
            if k in self.metadata:
                lines.append(f"  {k}: {self.metadata[k]}")
        return "\n".join(lines)


def tflite_counts(path: Path) -> tuple[int, int]:
    """``(parameters, MACs)`` of a TFLite model."""
    from ..runtime.session import _litert

    Interpreter, _ = _litert()
    interp = Interpreter(model_path=str(path), num_threads=1)
    interp.allocate_tensors()
    tensors = {t["index"]: t for t in interp.get_tensor_details()}
    ops = interp._get_ops_details()
    produced = {o for op in ops for o in op["outputs"]}
    graph_in = {d["index"] for d in interp.get_input_details()}
    const = {i for op in ops for i in op["inputs"] if i >= 0 and i not in produced and i not in graph_in}
    params = int(sum(int(np.prod(tensors[i]["shape"])) for i in const if i in tensors))
    macs = 0
    for op in ops:
        name, ins, outs = op["op_name"], op["inputs"], op["outputs"]
        try:
            if name == "CONV_2D":
                w, o = tensors[ins[1]]["shape"], tensors[outs[0]]["shape"]
                macs += int(np.prod(o)) * int(w[1] * w[2] * w[3])
            elif name == "DEPTHWISE_CONV_2D":
                w, o = tensors[ins[1]]["shape"], tensors[outs[0]]["shape"]
                macs += int(np.prod(o)) * int(w[1] * w[2])
            elif name == "FULLY_CONNECTED":
                w, o = tensors[ins[1]]["shape"], tensors[outs[0]]["shape"]
                macs += int(np.prod(o)) * int(w[-1])
            elif name == "TRANSPOSE_CONV":
                w, x = tensors[ins[1]]["shape"], tensors[ins[2]]["shape"]
                macs += int(np.prod(x)) * int(w[0] * w[1] * w[2])
            elif name == "BATCH_MATMUL":
                a, o = tensors[ins[0]]["shape"], tensors[outs[0]]["shape"]
                macs += int(np.prod(o)) * int(a[-1])
        except (KeyError, IndexError):
            continue
    return params, macs


def onnx_counts(path: Path) -> tuple[int | None, int | None]:
    """``(parameters, MACs)`` of an ONNX model (``None`` when ``onnx`` is not installed)."""
    try:
        import onnx
        from onnx import numpy_helper, shape_inference
    except ImportError:
        return None, None
    model = onnx.load(str(path))
    try:
        model = shape_inference.infer_shapes(model)
    except Exception:
        pass
    g = model.graph
    inits = {t.name: tuple(t.dims) for t in g.initializer}
    params = int(sum(int(np.prod(d)) if d else 1 for d in inits.values()))
    shapes: dict[str, tuple[int, ...]] = dict(inits)
    for vi in list(g.value_info) + list(g.output) + list(g.input):
        dims = tuple(d.dim_value if d.dim_value > 0 else 1 for d in vi.type.tensor_type.shape.dim)
        shapes.setdefault(vi.name, dims)
    # constants produced by Constant nodes / DequantizeLinear of initializers keep their shapes
    for node in g.node:
        if node.op_type == "Constant":
            for a in node.attribute:
                if a.name == "value":
                    shapes[node.output[0]] = tuple(numpy_helper.to_array(a.t).shape)
        if node.op_type in ("DequantizeLinear", "Cast", "Identity") and node.input[0] in shapes:
            shapes.setdefault(node.output[0], shapes[node.input[0]])
    macs = 0
    for node in g.node:
        op = node.op_type
        try:
            if op in ("Conv", "ConvInteger", "QLinearConv"):
                wname = node.input[3] if op == "QLinearConv" else node.input[1]
                w, o = shapes[wname], shapes[node.output[0]]
                macs += int(np.prod(o)) * int(np.prod(w[1:]))
            elif op == "ConvTranspose":
                w, x = shapes[node.input[1]], shapes[node.input[0]]
                macs += int(np.prod(x)) * int(np.prod(w[1:]))
            elif op in ("MatMul", "MatMulInteger", "Gemm", "QLinearMatMul"):
                a = shapes[node.input[0]]
                o = shapes[node.output[0]]
                macs += int(np.prod(o)) * int(a[-1])
        except (KeyError, IndexError):
            continue
    return params, macs


def model_facts(path: str | Path) -> ModelFacts:
    """Facts about a model file (see the module docstring)."""
    from ..runtime import open_session
    from .cache import sha256_of
    from .labels import embedded_metadata

    path = Path(path)
    sess = open_session(path, threads=1)
    suffix = path.suffix.lower()
    try:
        params, macs = tflite_counts(path) if suffix == ".tflite" else onnx_counts(path)
    except Exception as exc:  # counting is best effort; the tensors above are what matter
        raise ModelError(f"cannot count parameters of {path}: {exc}") from None
    meta = getattr(sess, "metadata", None) or embedded_metadata(path)
    return ModelFacts(path, path.stat().st_size, sha256_of(path), sess.backend,
                      [s.describe() for s in sess.inputs], [s.describe() for s in sess.outputs], params, macs,
                      {k: str(v) for k, v in meta.items() if k != "names"})
