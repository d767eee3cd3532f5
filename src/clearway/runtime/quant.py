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


def pixels_to_real(pixels: np.ndarray, scale: float = 1 / 255, offset: float = 0.0) -> np.ndarray:
    """``uint8`` pixels -> the real float32 values ``pixel * scale + offset`` a model input expects."""
    x = np.asarray(pixels).astype(np.float32)
    if scale != 1.0:
        x *= scale
    if offset:
        x += offset
    return x


_CODES = np.arange(256, dtype=np.uint8)


@dataclass(frozen=True)
class PixelQuantizer:
    """``uint8`` pixels -> the stored values of a per-tensor quantised image input, exactly.

    ``quantize(pixels_to_real(p, scale, offset), spec)`` depends on each pixel value alone, so
    ``table`` (its value for each of the 256 pixel values) reproduces it bit for bit. Two cases
    need no lookup: ``"xor"`` (int8, the table is ``p - 128``: scale 1/255, zero point -128 for
    ``pixel / 255``) is ``(p ^ 0x80).view(int8)``; ``"identity"`` (uint8, the table is ``p``) feeds
    the pixels as they are. Any other table is ``"table"`` (one lookup per pixel).

    Attributes:
        spec: the input tensor.
        kind: ``"xor"``, ``"identity"`` or ``"table"``.
        table: ``(256,)`` stored value of each pixel value, ``spec.dtype``.
    """

    spec: TensorSpec
    kind: str
    table: np.ndarray

    def __call__(self, pixels: np.ndarray) -> np.ndarray:
        """Stored values of ``uint8`` pixels, same shape."""
        p = np.asarray(pixels, np.uint8)
        if self.kind == "xor":
            return np.bitwise_xor(p, np.uint8(0x80)).view(np.int8)
        if self.kind == "identity":
            return p
        return self.table[p]

    def tensor(self, image: np.ndarray, layout: str) -> np.ndarray:
        """``H x W x C`` uint8 image -> contiguous ``[1, ...]`` stored tensor in ``layout`` (``nhwc``/``nchw``)."""
        q = self(image)[None]
        if layout == "nchw":
            q = q.transpose(0, 3, 1, 2)
        return np.ascontiguousarray(q)


def pixel_quantizer(spec: TensorSpec, scale: float = 1 / 255, offset: float = 0.0) -> PixelQuantizer | None:
    """The exact pixel quantiser of an 8-bit per-tensor input fed ``pixel * scale + offset``;
    ``None`` (use the general float path) for float or per-channel inputs."""
    if not spec.quantized or np.size(spec.scale) != 1 or np.dtype(spec.dtype) not in (np.int8, np.uint8):
        return None
    table = quantize(pixels_to_real(_CODES, scale, offset), spec)
    table.setflags(write=False)
    if table.dtype == np.int8 and np.array_equal(table, (_CODES ^ 0x80).view(np.int8)):
        kind = "xor"
    elif table.dtype == np.uint8 and np.array_equal(table, _CODES):
        kind = "identity"
    else:
        kind = "table"
    return PixelQuantizer(spec, kind, table)


def code_values(spec: TensorSpec) -> np.ndarray | None:
    """Real value of every code of an 8-bit per-tensor tensor (index ``code - iinfo.min``), or ``None``
    when the tensor is not such a tensor or the values do not grow strictly with the code (then
    comparisons and maxima cannot be taken on the stored codes)."""
    if not spec.quantized or np.size(spec.scale) != 1 or np.dtype(spec.dtype) not in (np.int8, np.uint8):
        return None
    info = np.iinfo(spec.dtype)
    values = dequantize(np.arange(info.min, info.max + 1).astype(spec.dtype), spec)
    if not (np.diff(values) > 0).all():
        return None
    values.setflags(write=False)
    return values
