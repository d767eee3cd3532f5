"""Pure maths that turn a raw depth-model map into *nearness* in ``[0, 1]`` (1 = near), and resize maps to the frame.

Steps (seed 002 §3.3 and seed 003 eq. 3.3):

1. :func:`to_inverse` turns the model output into a quantity that **grows with nearness**:
   inverse-depth outputs (MiDaS, Depth Anything) pass through; depth outputs (FastDepth,
   metres) become ``1 / depth`` so that nearness means normalised inverse depth for every
   model (depths ``<= 0`` are clamped to the smallest positive depth of the map).
2. :func:`scale_range` and :func:`normalise` min-max scale to ``[0, 1]`` (eq. 3.3), or, with
   ``method="percentile"``, scale between the ``(lo, hi)`` percentiles and clip, so one hot
   pixel cannot squash the whole map.
3. :func:`resize_map` resizes to the frame with **bicubic** interpolation
   (as seed 002). The estimator normalises at the model's resolution and resizes the finished
   maps (nearness, sigma, metres) once; :func:`to_nearness` resizes first, as the seeds do.

Documented safe results:

* **Non-finite values** (NaN, +-inf) are *unknown*: they are left out of the statistics and
  get nearness ``1.0`` (unknown is treated as near, the conservative choice); the returned
  ``valid`` mask is False there. A map with no finite value raises :class:`InputError`.
* **Constant maps** (max = min over the valid pixels, up to a relative 1e-5) carry no ordering: every valid pixel
  gets nearness ``0.5`` (neither clear nor touching) and ``degenerate`` is True.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..config import DepthConfig, field_default
from ..errors import InputError

CONSTANT_NEARNESS = 0.5
"""Nearness given to every pixel of a constant (no-information) map."""

UNKNOWN_NEARNESS = 1.0
"""Nearness given to non-finite (unknown) pixels: conservative, treated as near."""


@dataclass(frozen=True)
class Normalised:
    """A normalised map.

    Attributes:
        nearness: ``H x W`` float32 in ``[0, 1]``, 1 = near.
        valid: ``H x W`` bool, False where the input was not finite.
        lo, hi: the input values mapped to 0 and 1 (in the units of the inverse map).
        degenerate: True when the valid values were constant (nearness is then 0.5).
    """

    nearness: np.ndarray
    valid: np.ndarray
    lo: float
    hi: float
    degenerate: bool


def to_inverse(raw: np.ndarray, output: Literal["depth", "inverse_depth"]) -> np.ndarray:
    """A float32 map that grows with nearness; non-finite input stays NaN.

    ``output="depth"`` maps ``d -> 1 / d`` with ``d <= 0`` clamped to the smallest positive
    finite depth of the map (a network's zero is "as near as it can say", not infinitely near).
    """
    a = np.asarray(raw, np.float32)
    if output == "depth" and a.size and a.min() > 0 and np.isfinite(a).all():  # the common case, same values
        return np.divide(np.float32(1.0), a, dtype=np.float32)
    finite = np.isfinite(a)
    if output == "inverse_depth":
        return np.where(finite, a, np.nan).astype(np.float32)
    if output != "depth":
        raise InputError(f"unknown output convention '{output}' (expected 'depth' or 'inverse_depth')")
    pos = finite & (a > 0)
    if not pos.any():
        if finite.any():  # all zero/negative: no scale at all -> constant map
            return np.where(finite, np.float32(1.0), np.nan).astype(np.float32)
        return np.full(a.shape, np.nan, np.float32)
    floor = a[pos].min()
    d = np.where(finite, np.maximum(a, floor), np.nan)
    return (1.0 / d).astype(np.float32)


def resize_map(a: np.ndarray, size_hw: tuple[int, int], interpolation: str = "bicubic") -> np.ndarray:
    """Resize a float map to ``(H, W)`` (bicubic by default; NaN-aware: NaN pixels stay NaN, nearest)."""
    import cv2

    h, w = size_hw
    a = np.asarray(a, np.float32)
    if a.shape == (h, w):
        return a.copy()
    interp = {"bicubic": cv2.INTER_CUBIC, "bilinear": cv2.INTER_LINEAR, "nearest": cv2.INTER_NEAREST}[interpolation]
    finite = np.isfinite(a)
    if finite.all():
        return cv2.resize(a, (w, h), interpolation=interp)
    fill = float(np.nanmedian(a[finite])) if finite.any() else 0.0
    out = cv2.resize(np.where(finite, a, fill).astype(np.float32), (w, h), interpolation=interp)
    bad = cv2.resize((~finite).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
    out[bad] = np.nan
    return out


def clip_inplace(a: np.ndarray, lo: float, hi: float, *, finite: bool = False) -> np.ndarray:
    """``np.clip(a, lo, hi, out=a)``. ``finite=True`` promises that ``a`` holds no NaN: a contiguous
    float32 map is then clipped by OpenCV (the same values, ~25 % cheaper at frame size; OpenCV's
    min/max do not keep NaN, so the promise matters)."""
    if finite and a.dtype == np.float32 and a.flags.c_contiguous and a.ndim == 2:
        import cv2

        cv2.max(a, float(lo), dst=a)
        cv2.min(a, float(hi), dst=a)
        return a
    return np.clip(a, lo, hi, out=a)


def resize_mask(mask: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resize of a bool mask to ``(H, W)`` (as :func:`resize_map` places NaN pixels)."""
    import cv2

    h, w = size_hw
    m = np.asarray(mask, bool)
    if m.shape == (h, w):
        return m.copy()
    return cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)


def has_spread(lo: float, hi: float) -> bool:
    """Whether ``[lo, hi]`` is a real range, not a constant map blurred by float rounding (relative 1e-5)."""
    return hi - lo > 1e-5 * max(abs(lo), abs(hi)) + 1e-12


def value_range(a: np.ndarray, method: Literal["minmax", "percentile"] = "minmax",
                percentile: tuple[float, float] = field_default(DepthConfig, "percentile")) -> tuple[float, float]:
    """``(lo, hi)`` of the finite values: min/max, or the given percentiles (falls back to min/max if equal)."""
    vals = np.asarray(a, np.float32)
    finite = np.isfinite(vals)
    vals = vals.ravel() if finite.all() else vals[finite]
    if vals.size == 0:
        raise InputError("depth map has no finite value (all NaN/inf)")
    lo, hi = float(vals.min()), float(vals.max())
    if method == "percentile":
        p_lo, p_hi = percentile
        if not 0 <= p_lo < p_hi <= 100:
            raise InputError(f"percentile bounds must satisfy 0 <= lo < hi <= 100, got {percentile}")
        plo, phi = percentiles(vals, (p_lo, p_hi))
        if has_spread(plo, phi):
            lo, hi = plo, phi
    elif method != "minmax":
        raise InputError(f"unknown normalisation '{method}' (expected 'minmax' or 'percentile')")
    return lo, hi


def order_statistics(values: np.ndarray, ranks: Sequence[int]) -> np.ndarray:
    """The ``ranks``-th smallest of the finite 1-D ``values`` (0-based), exactly as ``np.partition`` would.

    For large arrays each close group of ranks is first bracketed from a sorted strided sample
    (Floyd & Rivest's idea, CACM 1975): the values inside ``[a, b]`` are counted and only those few
    are partitioned. When a bracket misses (the count shows it), the whole array is partitioned."""
    v = np.asarray(values).ravel()
    ks = np.asarray(ranks, np.intp)
    n = v.size
    if n < 8192 or ks.size == 0:
        return np.partition(v, np.unique(ks))[ks]
    sample = np.sort(v[:: n // 2048])
    m = sample.size
    out = np.empty(ks.size, v.dtype)
    for group in _rank_groups(ks, n):
        k_lo, k_hi = int(ks[group].min()), int(ks[group].max())
        p = min(max(k_lo / n, 1.0 / m), 1.0 - 1.0 / m)
        margin = 5.0 * np.sqrt(m * p * (1.0 - p)) + 2.0  # 5 sigma of a sample rank
        r_lo, r_hi = int(np.floor(k_lo / n * m - margin)), int(np.ceil(k_hi / n * m + margin))
        inside = v >= sample[r_lo] if r_lo >= 0 else np.ones(n, bool)
        first = n - int(np.count_nonzero(inside))
        if r_hi < m:
            inside &= v <= sample[r_hi]
        picked = v[inside]
        if not first <= k_lo or first + picked.size <= k_hi:  # the bracket missed: no shortcut
            return np.partition(v, np.unique(ks))[ks]
        out[group] = np.partition(picked, np.unique(ks[group] - first))[ks[group] - first]
    return out


def _rank_groups(ks: np.ndarray, n: int) -> list[np.ndarray]:
    """Indices of ``ks`` in groups of ranks within 1 % of ``n`` of each other (one bracket each)."""
    order = np.argsort(ks, kind="stable")
    groups: list[list[int]] = []
    for i in order:
        if groups and ks[i] - ks[groups[-1][0]] <= max(1, n // 100):
            groups[-1].append(int(i))
        else:
            groups.append([int(i)])
    return [np.asarray(g, np.intp) for g in groups]


def percentiles(values: np.ndarray, q: Sequence[float]) -> tuple[float, ...]:
    """``np.percentile(values, q)`` (method ``"linear"``) of a 1-D array of finite floats.

    The same values as numpy (its virtual index ``q / 100 * (n - 1)`` and its two-sided lerp),
    from :func:`order_statistics` instead of a full partition: at a depth model's 50 k pixels
    numpy's general path is most of the normalisation's cost."""
    v = np.asarray(values).ravel()
    n = v.size
    idx = np.asarray(q, np.float64) / 100.0 * (n - 1)
    below = np.floor(idx).astype(np.intp)
    above = np.minimum(below + 1, n - 1)
    stats = order_statistics(v, np.concatenate([below, above]))
    a, b = stats[: below.size], stats[below.size:]
    t = idx - below
    diff = b - a
    out = a + diff * t
    np.subtract(b, diff * (1 - t), out=out, where=t >= 0.5)
    return tuple(float(x) for x in out)


def scale_range(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``clip((a - lo) / (hi - lo), 0, 1)``; ``0.5`` everywhere when ``hi <= lo``; NaN -> :data:`UNKNOWN_NEARNESS`."""
    a = np.asarray(a, np.float32)
    if has_spread(lo, hi):
        out = np.subtract(a, lo, dtype=np.float32)
        out /= hi - lo
        np.clip(out, 0.0, 1.0, out=out)
    else:
        out = np.full(a.shape, CONSTANT_NEARNESS, np.float32)
    finite = np.isfinite(a)
    if not finite.all():
        out[~finite] = UNKNOWN_NEARNESS
    return out


def normalise(inverse: np.ndarray, method: Literal["minmax", "percentile"] = "minmax",
              percentile: tuple[float, float] = field_default(DepthConfig, "percentile")) -> Normalised:
    """Nearness in ``[0, 1]`` from a map that grows with nearness (see the module notes)."""
    a = np.asarray(inverse, np.float32)
    if a.ndim != 2 or a.size == 0:
        raise InputError(f"depth map must be a non-empty HxW array, got shape {a.shape}")
    lo, hi = value_range(a, method, percentile)
    return Normalised(scale_range(a, lo, hi), np.isfinite(a), lo, hi, not has_spread(lo, hi))


def to_nearness(raw: np.ndarray, output: Literal["depth", "inverse_depth"], size_hw: tuple[int, int] | None = None,
                method: Literal["minmax", "percentile"] = "minmax",
                percentile: tuple[float, float] = field_default(DepthConfig, "percentile")) -> Normalised:
    """The whole chain for one map: :func:`to_inverse`, bicubic :func:`resize_map` to ``size_hw``, :func:`normalise`."""
    inv = to_inverse(raw, output)
    if size_hw is not None:
        inv = resize_map(inv, size_hw)
    return normalise(inv, method, percentile)
