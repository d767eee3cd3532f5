"""Per-pixel depth uncertainty from N stochastic passes (seed 003 §3.0.3, Alg. 1).

Alg. 1: run the model N times with dropout active, ``mu = mean(D_i)`` and the unbiased
``sigma = sqrt(sum((D_i - mu)^2) / (N - 1))``. Two ways to make passes differ:

* **MC dropout** (:func:`enable_mc_dropout`): for ONNX graphs that contain ``Dropout``
  nodes, a copy of the graph is written in which every Dropout is replaced by its
  training-mode computation (random mask, inverted scaling), so ONNX Runtime drops units
  on every run. This is the seed's method.
* **Test-time augmentation** (:class:`TTAParams`), for models without dropout (FastDepth,
  the usual MiDaS / Depth Anything exports): pass 0 is the plain input; pass ``i >= 1``
  applies a horizontal flip on odd ``i``, a zoom-out by ``s ~ U(0.9, 1.0)`` with reflected
  borders from ``i >= 2``, and a photometric jitter ``x * a + b`` with ``a ~ U(0.9, 1.1)``,
  ``b ~ U(-0.05, 0.05)`` (pixels in ``[0, 1]``) on every ``i >= 1``. Each output is mapped
  back to the plain input's pixel grid before the statistics. The spread measures how
  stable the prediction is under small, label-preserving changes of the input.

With ``N = 1`` there is one deterministic pass (dropout off) and ``sigma = 0``.
Samples are expressed in nearness units by the caller (see ``DepthEstimator``), so sigma
is comparable with seed 003's ``tau_u = 0.3``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, ModelError, require


def mc_statistics(samples: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and unbiased standard deviation over passes (Alg. 1); ``sigma = 0`` for one pass."""
    if len(samples) == 0:
        raise InputError("uncertainty needs at least one pass")
    if len(samples) == 1:
        mu = np.array(samples[0], np.float32)  # a copy: the caller's buffer may be reused
        return mu, np.zeros_like(mu)
    stack = np.stack([np.asarray(s, np.float32) for s in samples])
    mu = stack.mean(axis=0)
    return mu, stack.std(axis=0, ddof=1).astype(np.float32)


# --------------------------------------------------------------------------- TTA


@dataclass(frozen=True)
class TTAParams:
    """One augmentation: horizontal ``flip``, zoom-out ``scale`` (<= 1), photometric ``gain``/``bias``."""

    flip: bool = False
    scale: float = 1.0
    gain: float = 1.0
    bias: float = 0.0

    @property
    def identity(self) -> bool:
        return not self.flip and self.scale == 1.0 and self.gain == 1.0 and self.bias == 0.0


def tta_schedule(n: int, seed: int = 0, scale_range: tuple[float, float] = (0.9, 1.0),
                 gain_range: tuple[float, float] = (0.9, 1.1), bias_range: tuple[float, float] = (-0.05, 0.05)
                 ) -> list[TTAParams]:
    """The ``n`` augmentations of one frame (pass 0 is the identity); reproducible for a ``seed``."""
    rng = np.random.default_rng(seed)
    out = [TTAParams()]
    for i in range(1, n):
        out.append(TTAParams(
            flip=i % 2 == 1,
            scale=float(rng.uniform(*scale_range)) if i >= 2 else 1.0,
            gain=float(rng.uniform(*gain_range)),
            bias=float(rng.uniform(*bias_range)),
        ))
    return out


def _zoom_box(h: int, w: int, scale: float) -> tuple[int, int, int, int]:
    sh, sw = max(2, round(h * scale)), max(2, round(w * scale))
    top, left = (h - sh) // 2, (w - sw) // 2
    return top, left, sh, sw


def apply_tta(image: np.ndarray, p: TTAParams) -> np.ndarray:
    """Augment an ``h x w x 3`` float image with pixels in ``[0, 1]`` (network input size)."""
    import cv2

    x = np.asarray(image, np.float32)
    if p.gain != 1.0 or p.bias != 0.0:
        x = np.clip(x * p.gain + p.bias, 0.0, 1.0)
    if p.flip:
        x = x[:, ::-1]
    if p.scale != 1.0:
        h, w = x.shape[:2]
        top, left, sh, sw = _zoom_box(h, w, p.scale)
        small = cv2.resize(np.ascontiguousarray(x), (sw, sh), interpolation=cv2.INTER_AREA)
        x = cv2.copyMakeBorder(small, top, h - sh - top, left, w - sw - left, cv2.BORDER_REFLECT_101)
    return np.ascontiguousarray(x, np.float32)


def invert_tta(out: np.ndarray, p: TTAParams) -> np.ndarray:
    """Map an ``h x w`` model output of an augmented input back onto the plain input's pixels."""
    import cv2

    y = np.asarray(out, np.float32)
    if p.scale != 1.0:
        h, w = y.shape
        top, left, sh, sw = _zoom_box(h, w, p.scale)
        y = cv2.resize(np.ascontiguousarray(y[top:top + sh, left:left + sw]), (w, h), interpolation=cv2.INTER_LINEAR)
    if p.flip:
        y = y[:, ::-1]
    return np.ascontiguousarray(y, np.float32)


# --------------------------------------------------------------------------- MC dropout


def dropout_nodes(model_path: str | Path) -> int:
    """Number of ``Dropout`` nodes in an ONNX graph (0 for other formats, or when ``onnx`` is not installed)."""
    path = Path(model_path)
    if path.suffix.lower() != ".onnx":
        return 0
    try:
        import onnx
    except ImportError:
        return 0

    model = onnx.load(str(path), load_external_data=False)
    return sum(1 for n in model.graph.node if n.op_type == "Dropout")


def _ratio_of(node: object, initializers: dict[str, np.ndarray]) -> float:
    """The drop probability of a Dropout node: its ratio input / attribute, else ONNX's default 0.5."""
    if len(node.input) > 1 and node.input[1]:  # type: ignore[attr-defined]
        name = node.input[1]  # type: ignore[attr-defined]
        if name not in initializers:
            raise ModelError(f"Dropout '{node.name}' takes its ratio from a computed tensor '{name}'; "  # type: ignore[attr-defined]
                             "cannot rewrite it for MC dropout")
        return float(initializers[name].reshape(-1)[0])
    for a in node.attribute:  # type: ignore[attr-defined]
        if a.name == "ratio":
            return float(a.f)
    return 0.5


def enable_mc_dropout(model_path: str | Path, out_path: str | Path, ratio: float | None = None) -> int:
    """Write a copy of an ONNX model whose Dropout nodes drop units at inference; returns their count.

    Each ``Dropout(X)`` becomes ``X * (RandomUniformLike(X) >= p) / (1 - p)`` — inverted dropout, the
    training-mode behaviour of the ONNX operator — built from plain inference ops. (Setting the
    node's ``training_mode`` input is not enough: ONNX Runtime's ``EliminateDropout`` optimisation
    removes Dropout nodes that do not produce a graph output whatever that input says.)
    ``ratio`` overrides ``p`` (default: the node's own, or ONNX's 0.5).
    Raises :class:`ModelError` if the graph has no Dropout node, or one whose mask output is used.
    """
    onnx = require("onnx", "onnx", "MC-dropout graph rewriting")
    from onnx import TensorProto, helper, numpy_helper

    model = onnx.load(str(model_path))
    graph = model.graph
    drops = [n for n in graph.node if n.op_type == "Dropout"]
    if not drops:
        raise ModelError(f"{Path(model_path).name} has no Dropout node: MC dropout is impossible (use 'tta')")
    if ratio is not None and not 0.0 <= ratio < 1.0:
        raise InputError(f"dropout ratio must be in [0, 1), got {ratio}")
    used = {i for n in graph.node for i in n.input} | {o.name for o in graph.output}
    inits = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    new_nodes = []
    for k, n in enumerate(graph.node):
        if n.op_type != "Dropout":
            new_nodes.append(n)
            continue
        if len(n.output) > 1 and n.output[1] and n.output[1] in used:
            raise ModelError(f"Dropout '{n.name}' has its mask output in use; cannot rewrite it for MC dropout")
        p = _ratio_of(n, inits) if ratio is None else float(ratio)
        if not 0.0 <= p < 1.0:
            raise ModelError(f"Dropout '{n.name}' has ratio {p}, outside [0, 1)")
        tag = f"clearway_mc{k}"
        graph.initializer.extend([helper.make_tensor(f"{tag}_p", TensorProto.FLOAT, [], [p]),
                                  helper.make_tensor(f"{tag}_scale", TensorProto.FLOAT, [], [1.0 / (1.0 - p)])])
        x = n.input[0]
        new_nodes += [
            helper.make_node("RandomUniformLike", [x], [f"{tag}_u"], name=f"{tag}_uniform"),
            helper.make_node("Less", [f"{tag}_u", f"{tag}_p"], [f"{tag}_drop"], name=f"{tag}_less"),
            helper.make_node("Not", [f"{tag}_drop"], [f"{tag}_keep"], name=f"{tag}_not"),
            helper.make_node("Cast", [f"{tag}_keep"], [f"{tag}_mask"], to=TensorProto.FLOAT, name=f"{tag}_cast"),
            helper.make_node("Mul", [x, f"{tag}_mask"], [f"{tag}_kept"], name=f"{tag}_mul"),
            helper.make_node("Mul", [f"{tag}_kept", f"{tag}_scale"], [n.output[0]], name=f"{tag}_rescale"),
        ]
    del graph.node[:]
    graph.node.extend(new_nodes)
    onnx.save(model, str(out_path))
    return len(drops)
