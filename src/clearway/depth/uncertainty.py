"""Per-pixel depth uncertainty from N stochastic passes (seed 003 §3.0.3, Alg. 1).

Alg. 1: run the model N times with dropout active, ``mu = mean(D_i)`` and the unbiased
``sigma = sqrt(sum((D_i - mu)^2) / (N - 1))``. Two ways to make passes differ:

* **MC dropout** (:func:`enable_mc_dropout`): for ONNX graphs that contain ``Dropout``
  nodes, the graph is rewritten so each Dropout runs in training mode (its
  ``training_mode`` input becomes a constant ``True``), so ONNX Runtime drops units on
  every run. This is the seed's method.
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

from ..errors import InputError, ModelError

MC_TRAINING_FLAG = "clearway_mc_dropout_training"


def mc_statistics(samples: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and unbiased standard deviation over passes (Alg. 1); ``sigma = 0`` for one pass."""
    if len(samples) == 0:
        raise InputError("uncertainty needs at least one pass")
    stack = np.stack([np.asarray(s, np.float32) for s in samples])
    mu = stack.mean(axis=0)
    if len(samples) == 1:
        return mu, np.zeros_like(mu)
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
    """Number of ``Dropout`` nodes in an ONNX graph (0 for other formats)."""
    path = Path(model_path)
    if path.suffix.lower() != ".onnx":
        return 0
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    return sum(1 for n in model.graph.node if n.op_type == "Dropout")


def enable_mc_dropout(model_path: str | Path, out_path: str | Path, ratio: float | None = None) -> int:
    """Write a copy of an ONNX model whose Dropout nodes stay active at inference; returns their count.

    Each Dropout (opset >= 12) gets ``training_mode = True`` as a constant initializer; ``ratio``
    overrides the drop probability (default: the node's own, or ONNX's 0.5 if it has none).
    Raises :class:`ModelError` if the graph has no Dropout or an opset below 12.
    """
    import onnx
    from onnx import TensorProto, helper

    model = onnx.load(str(model_path))
    opset = max((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), default=0)
    nodes = [n for n in model.graph.node if n.op_type == "Dropout"]
    if not nodes:
        raise ModelError(f"{Path(model_path).name} has no Dropout node: MC dropout is impossible (use 'tta')")
    if opset < 12:
        raise ModelError(f"{Path(model_path).name}: MC dropout needs ONNX opset >= 12 (Dropout training_mode), "
                         f"model has opset {opset}")
    if ratio is not None and not 0.0 <= ratio < 1.0:
        raise InputError(f"dropout ratio must be in [0, 1), got {ratio}")
    inits = model.graph.initializer
    inits.append(helper.make_tensor(MC_TRAINING_FLAG, TensorProto.BOOL, [], [True]))
    if ratio is not None:
        inits.append(helper.make_tensor(MC_TRAINING_FLAG + "_ratio", TensorProto.FLOAT, [], [float(ratio)]))
    for n in nodes:
        args = list(n.input) + [""] * (3 - len(n.input))
        if ratio is not None:
            args[1] = MC_TRAINING_FLAG + "_ratio"
        args[2] = MC_TRAINING_FLAG
        del n.input[:]
        n.input.extend(args)
    onnx.save(model, str(out_path))
    return len(nodes)
