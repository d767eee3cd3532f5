"""Affine quantisation, ``real = (q - zero_point) * scale``, per-tensor or per-channel."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TensorSpec:
    """A model tensor.

    Attributes:
        name: tensor name in the graph.
        shape: dimensions; ``-1`` for dynamic ones.
        dtype: storage dtype (``int8``, ``uint8``, ``float32``, ...).
        scale: quantisation scale(s), ``None`` for float tensors; one value or one per channel.
        zero_point: quantisation zero point(s), same length as ``scale``.
        axis: channel axis of per-channel parameters (``None`` = per-tensor).
    """

    name: str
    shape: tuple[int, ...]
    dtype: np.dtype
    scale: np.ndarray | None = None
    zero_point: np.ndarray | None = None
    axis: int | None = None

    @property
    def quantized(self) -> bool:
        return self.scale is not None and np.issubdtype(self.dtype, np.integer)

    def describe(self) -> str:
        q = ""
        if self.quantized:
            s = self.scale if self.scale.size > 1 else self.scale.item()
            z = self.zero_point if self.zero_point.size > 1 else self.zero_point.item()
            q = f" quant(scale={s}, zero_point={z}{'' if self.axis is None else f', axis={self.axis}'})"
        return f"{self.name}: {list(self.shape)} {np.dtype(self.dtype).name}{q}"


def _params(spec: TensorSpec, ndim: int) -> tuple[np.ndarray, np.ndarray]:
    scale = np.asarray(spec.scale, np.float32)
    zp = np.asarray(spec.zero_point, np.float32)
    if scale.size > 1 and spec.axis is not None:
        shape = [1] * ndim
        shape[spec.axis] = scale.size
        scale, zp = scale.reshape(shape), zp.reshape(shape)
    else:
        scale, zp = scale.reshape(-1)[0], zp.reshape(-1)[0]
    return scale, zp


def dequantize(q: np.ndarray, spec: TensorSpec) -> np.ndarray:
    """Stored values -> real float32 values (float tensors pass through as float32)."""
    if not spec.quantized:
        return np.asarray(q, np.float32)
    scale, zp = _params(spec, np.ndim(q))
    return (np.asarray(q, np.float32) - zp) * scale


def quantize(x: np.ndarray, spec: TensorSpec) -> np.ndarray:
    """Real values -> stored dtype, rounded and saturated (float tensors are cast)."""
    if not spec.quantized:
        return np.asarray(x, spec.dtype)
    scale, zp = _params(spec, np.ndim(x))
    info = np.iinfo(spec.dtype)
    q = np.rint(np.asarray(x, np.float32) / scale + zp)
    return np.clip(q, info.min, info.max).astype(spec.dtype)
