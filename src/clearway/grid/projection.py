"""Project model outputs onto a ``rows x cols`` obstacle matrix (seed 000 §III-C).

Conventions: boxes are ``x1, y1, x2, y2`` in **frame pixels** (continuous coordinates,
pixel ``i`` spans ``[i, i + 1)``); ``image_size`` is ``(width, height)`` in pixels; grids
are row-major bool arrays, row 0 at the top. Cell ``(r, c)`` spans
``[c*W/cols, (c+1)*W/cols) x [r*H/rows, (r+1)*H/rows)`` (:class:`~clearway.types.ObstacleGrid`).

Rules
-----
* **Boxes**: a cell is 1 when a box overlaps it with positive area (the seed's rule).
  With ``min_overlap = f > 0`` a single box must cover at least ``f`` of the cell's area.
  Boxes are clipped to the frame; zero-area boxes are ignored; NaN / infinite /
  inverted boxes raise :class:`~clearway.errors.InputError`.
* **Dense maps** (a FOMO score map of any ``h x w`` or a frame-resolution obstacle /
  nearness map): map pixel ``i`` belongs to every cell its area overlaps (so maps whose
  size does not divide the grid are handled exactly); ``mean`` and ``share`` are
  area-weighted, ``max`` / ``min`` take every overlapping pixel.
* **Distances**: per-cell ``nearest_m`` is the minimum metric distance of the obstacle
  evidence inside the cell (``NaN`` = none or unknown). Range masking drops obstacles whose
  known distance exceeds ``max_range_m``; unknown distances are kept (fail-safe).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import InputError

MAX_CELLS = 64


# --------------------------------------------------------------------------- validation


def check_grid_size(rows: int, cols: int) -> tuple[int, int]:
    """Validate ``rows x cols`` (integers in ``1..64``)."""
    for name, v in (("rows", rows), ("cols", cols)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise InputError(f"grid {name} must be an integer, got {v!r}")
        if not 1 <= int(v) <= MAX_CELLS:
            raise InputError(f"grid {name} must be in 1..{MAX_CELLS}, got {v}")
    return int(rows), int(cols)


def check_image_size(image_size: tuple[float, float]) -> tuple[float, float]:
    """Validate ``(width, height)`` in pixels (finite, > 0)."""
    try:
        w, h = (float(v) for v in image_size)
    except (TypeError, ValueError):
        raise InputError(f"image_size must be (width, height), got {image_size!r}") from None
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
        raise InputError(f"image_size must be positive (width, height), got {image_size!r}")
    return w, h


def _as_boxes(xyxy: np.ndarray) -> np.ndarray:
    b = np.asarray(xyxy)
    if b.dtype != np.float32 and b.dtype != np.float64:
        if not np.issubdtype(b.dtype, np.number):
            raise InputError(f"boxes must be numeric, got dtype {b.dtype}")
        b = b.astype(np.float64)
    if b.ndim != 2 or b.shape[1] != 4:
        if b.size == 0:
            return np.zeros((0, 4), np.float64)
        raise InputError(f"boxes must have shape (N, 4) x1, y1, x2, y2; got {b.shape}")
    return b


def _diagnose(b: np.ndarray) -> np.ndarray:
    """Raise for NaN/inf/inverted boxes; return the boxes with zero area removed."""
    b64 = b.astype(np.float64)
    if not np.isfinite(b64).all():
        bad = int(np.flatnonzero(~np.isfinite(b64).all(axis=1))[0])
        raise InputError(f"box {bad} has NaN or infinite coordinates: {b64[bad].tolist()}")
    inverted = (b64[:, 2] < b64[:, 0]) | (b64[:, 3] < b64[:, 1])
    if inverted.any():
        bad = int(np.flatnonzero(inverted)[0])
        raise InputError(f"box {bad} is inverted (x2 < x1 or y2 < y1): {b64[bad].tolist()}")
    keep = (b64[:, 2] > b64[:, 0]) & (b64[:, 3] > b64[:, 1])
    return b[keep]


def cell_edges(size: float, n: int) -> np.ndarray:
    """The ``n + 1`` cell boundaries ``k * size / n`` (pixels), float64."""
    return np.arange(n + 1, dtype=np.float64) * size / n


# --------------------------------------------------------------------------- boxes


def _as_dtype(t: np.ndarray, dtype: str, side: str) -> np.ndarray:
    """Thresholds ``t`` (float64) in ``dtype`` such that ``x < t`` (``side="lt"``) or ``x > t`` (``"gt"``)
    gives the same answer for every ``x`` of that dtype as the exact float64 comparison."""
    if dtype == "d":
        return t
    t32 = t.astype(np.float32)
    if side == "lt":  # the smallest float32 >= t
        return np.where(t32 < t, np.nextafter(t32, np.float32(np.inf)), t32)
    return np.where(t32 > t, np.nextafter(t32, np.float32(-np.inf)), t32)  # the largest float32 <= t


@lru_cache(maxsize=64)
def _edges(w: float, h: float, rows: int, cols: int, dtype: str = "d") -> tuple[np.ndarray, ...]:
    """Cell edges ``(x_hi, x_lo, y_hi, y_lo, hi, lo)`` (read-only) of a validated frame size and grid:
    column ``c`` spans ``[x_lo[c], x_hi[c])``, row ``r`` spans ``[y_lo[r], y_hi[r])``; ``hi`` / ``lo`` are
    the x (row 0) and y (row 1) edges padded to ``k = max(rows, cols)``, shaped ``(2, k, 1)``. For
    ``dtype="f"`` they are float32 values rounded so that ``x < x_hi`` and ``x > x_lo`` on float32 boxes
    are exact."""
    rows, cols = check_grid_size(rows, cols)
    w, h = check_image_size((w, h))
    ex, ey = cell_edges(w, cols), cell_edges(h, rows)
    out = (_as_dtype(ex[1:], dtype, "lt"), _as_dtype(ex[:-1], dtype, "gt"),
           _as_dtype(ey[1:], dtype, "lt"), _as_dtype(ey[:-1], dtype, "gt"))
    k = max(rows, cols)  # (2, k) tables for one comparison per side; padding never overlaps
    hi = np.full((2, k), -np.inf, out[0].dtype)
    lo = np.full((2, k), np.inf, out[0].dtype)
    hi[0, :cols], lo[0, :cols], hi[1, :rows], lo[1, :rows] = out[0], out[1], out[2], out[3]
    out = (*out, hi[:, :, None].copy(), lo[:, :, None].copy())
    for a in out:
        a.setflags(write=False)
    return out


_FAST: dict[tuple, tuple[np.ndarray, ...]] = {}  # (image_size, rows, cols, dtype char) -> edges


def _lookup(image_size: tuple[float, float], rows: int, cols: int, dtype: str = "d"):
    try:
        w, h = image_size
        return _edges(w, h, rows, cols, dtype)
    except (TypeError, ValueError):  # unhashable or not a pair: validate for a clear message
        check_grid_size(rows, cols)
        w, h = check_image_size(image_size)
        return _edges(w, h, rows, cols, dtype)


def _box_masks(b: np.ndarray, w: float, h: float, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-box column and row overlap masks ``C (N, cols)`` and ``R (N, rows)``.

    Box ``x1, x2`` overlaps column ``c`` with positive width when ``x1 < x_hi[c]`` and
    ``x2 > x_lo[c]`` (the same for rows); float32 boxes are compared with float32 edges rounded
    to give the exact answer (:func:`_edges`), and no BLAS call is involved.
    """
    x_hi, x_lo, y_hi, y_lo = _lookup((w, h), rows, cols, "f" if b.dtype.char == "f" else "d")[:4]
    c = (b[:, 0:1] < x_hi) & (b[:, 2:3] > x_lo)
    r = (b[:, 1:2] < y_hi) & (b[:, 3:4] > y_lo)
    return c, r


def _all_proper(b: np.ndarray, bt: np.ndarray) -> bool:
    """Every box finite with positive width and height (False for NaN / inf / inverted / zero-area).
    ``bt``: ``b.T`` as a contiguous copy (contiguous rows compare 2x faster than the strided view)."""
    # x1 < x2 and y1 < y2 (False for NaN), and every coordinate finite
    return b"\x00" not in np.less(bt[:2], bt[2:]).tobytes() and b"\x00" not in np.isfinite(b).tobytes()


MATMUL_MAX_WORK = 16384
"""Boxes x cells up to which :func:`project_boxes` joins row and column masks with a bool matrix
product; above it, rows of column bitmasks (:func:`_bitmask_rows`)."""

_LOW_BITS = np.array([(1 << k) - 1 for k in range(65)], dtype=np.uint64)  # k lowest bits set
_BIT = np.arange(64, dtype=np.uint64)


def _bitmask_rows(b: np.ndarray, edges: tuple[np.ndarray, ...], rows: int, cols: int) -> np.ndarray:
    """Union of boxes as integer cell ranges: each box's columns ``[c0, c1)`` become one 64-bit mask
    (``cols <= 64``), each row ORs the masks of the boxes that overlap it, and the bits are unpacked.
    O(boxes x rows + cells); the same cells as :func:`_box_masks` (``searchsorted`` on the float64
    edges makes the same comparisons)."""
    x_hi, x_lo, y_hi, y_lo = edges[:4]
    b = b.astype(np.float64, copy=False)
    c0 = np.searchsorted(x_hi, b[:, 0], side="right")  # first column with x1 < x_hi[c]
    c1 = np.searchsorted(x_lo, b[:, 2], side="left")  # the columns with x_lo[c] < x2 are c < c1
    colmask = _LOW_BITS[c1] & ~_LOW_BITS[c0]  # empty when c1 <= c0
    overlap = (b[:, 1:2] < y_hi) & (b[:, 3:4] > y_lo)  # (N, rows)
    per_row = np.bitwise_or.reduce(np.where(overlap, colmask[:, None], np.uint64(0)), axis=0)
    return ((per_row[:, None] >> _BIT[:cols]) & np.uint64(1)).astype(bool)


def project_boxes(xyxy: np.ndarray, image_size: tuple[float, float], rows: int, cols: int,
                  min_overlap: float) -> np.ndarray:
    """Obstacle matrix of boxes: ``rows x cols`` bool, True where a box overlaps the cell.

    Args:
        xyxy: ``(N, 4)`` boxes in pixels of the frame of size ``image_size = (W, H)``.
        min_overlap: fraction of the cell's area one box must cover (0 = any positive overlap).

    Few boxes x cells join per-box row and column masks (a bool matrix product, numpy's own loop);
    more go through integer column ranges (:func:`_bitmask_rows`). Neither calls BLAS, so the time
    does not depend on BLAS threads.
    """
    b = xyxy if type(xyxy) is np.ndarray else np.asarray(xyxy)
    if b.dtype.char not in "fd" or b.ndim != 2 or b.shape[1] != 4:
        b = _as_boxes(b)
    try:  # validated edges for this frame size, grid and dtype (a dict hit costs ~0.1 us)
        edges = _FAST[(image_size, rows, cols, b.dtype.char)]
    except (KeyError, TypeError):
        edges = _lookup(image_size, rows, cols, b.dtype.char)  # validates rows, cols and image_size
        if type(image_size) is tuple and len(_FAST) < 256:
            _FAST[(image_size, rows, cols, b.dtype.char)] = edges
    if min_overlap and not 0.0 <= min_overlap <= 1.0:
        raise InputError(f"min_overlap must be in [0, 1], got {min_overlap}")
    if len(b) == 0:
        return np.zeros((rows, cols), bool)
    bt = b.T.copy()  # (4, N) contiguous rows x1, y1, x2, y2
    if not _all_proper(b, bt):  # some box is NaN/inf/inverted (raises) or zero-area (dropped)
        b = _diagnose(b)
        if len(b) == 0:
            return np.zeros((rows, cols), bool)
        bt = b.T.copy()
    if min_overlap:
        return coverage(b, (float(image_size[0]), float(image_size[1])), rows, cols) >= min_overlap
    if len(b) * rows * cols > MATMUL_MAX_WORK:
        return _bitmask_rows(b, _lookup(image_size, rows, cols), rows, cols)
    # _box_masks in one comparison per side: (2, k, N) = x / y overlaps of every column / row
    both = (bt[0:2, None] < edges[4]) & (bt[2:4, None] > edges[5])
    return both[1, :rows] @ both[0, :cols].T  # contiguous rows x cols


def coverage(xyxy: np.ndarray, image_size: tuple[float, float], rows: int, cols: int) -> np.ndarray:
    """Largest fraction of each cell's area covered by a single box, ``rows x cols`` float64."""
    w, h = image_size
    b = _as_boxes(xyxy).astype(np.float64)
    if len(b) == 0:
        return np.zeros((rows, cols))
    ex, ey = cell_edges(w, cols), cell_edges(h, rows)
    ox = np.clip(np.minimum(b[:, 2:3], ex[1:]) - np.maximum(b[:, 0:1], ex[:-1]), 0, None)  # (N, cols)
    oy = np.clip(np.minimum(b[:, 3:4], ey[1:]) - np.maximum(b[:, 1:2], ey[:-1]), 0, None)  # (N, rows)
    area = (w / cols) * (h / rows)
    return ((oy[:, :, None] * ox[:, None, :]) / area).max(axis=0)


def boxes_nearest(xyxy: np.ndarray, distance_m: np.ndarray, image_size: tuple[float, float],
                  rows: int, cols: int) -> np.ndarray:
    """Per cell, the smallest known ``distance_m`` of the boxes overlapping it (``NaN`` = none)."""
    rows, cols = check_grid_size(rows, cols)
    w, h = check_image_size(image_size)
    b = _as_boxes(xyxy)
    d = np.asarray(distance_m, np.float64).reshape(-1)
    if len(d) != len(b):
        raise InputError(f"distance_m has {len(d)} entries for {len(b)} boxes")
    out = np.full((rows, cols), np.nan, np.float32)
    if len(b) == 0:
        return out
    c, r = _box_masks(b, w, h, rows, cols)
    cells = r[:, :, None] & c[:, None, :]  # (N, rows, cols)
    dd = np.where(np.isfinite(d), d, np.inf)[:, None, None]
    near = np.where(cells, dd, np.inf).min(axis=0)
    out[np.isfinite(near)] = near[np.isfinite(near)]
    return out


def boxes_mask(xyxy: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``H x W`` bool raster of the union of boxes (pixels a box overlaps with positive area)."""
    hgt, wid = int(shape[0]), int(shape[1])
    b = _as_boxes(xyxy)
    if len(b) == 0:
        return np.zeros((hgt, wid), bool)
    b = _diagnose(b).astype(np.float64)
    px, py = np.arange(wid), np.arange(hgt)
    cm = (px[None] < b[:, 2:3]) & (px[None] + 1 > b[:, 0:1])  # (N, W)
    rm = (py[None] < b[:, 3:4]) & (py[None] + 1 > b[:, 1:2])  # (N, H)
    return rm.T @ cm


# --------------------------------------------------------------------------- dense maps


def _check_map(a: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError(f"{name} must be a non-empty 2-D (h x w) array, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.number) and a.dtype != bool:
        raise InputError(f"{name} must be numeric, got dtype {a.dtype}")
    a = a.astype(np.float32, copy=False)
    if not np.isfinite(a).all():
        raise InputError(f"{name} contains NaN or infinite values")
    return a


def _pixel_ranges(n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``[lo, hi)`` whose span overlaps each of ``k`` cells over ``n`` pixels."""
    cell = np.arange(k, dtype=np.int64)
    return (cell * n) // k, -((-(cell + 1) * n) // k)


def _weights(n: int, k: int) -> np.ndarray:
    """``k x n`` overlap lengths of pixel spans with cell spans, rows normalised to sum 1."""
    e = np.arange(k + 1, dtype=np.float64) * n / k
    p = np.arange(n + 1, dtype=np.float64)
    wgt = np.clip(np.minimum(e[1:, None], p[None, 1:]) - np.maximum(e[:-1, None], p[None, :-1]), 0, None)
    return wgt / wgt.sum(axis=1, keepdims=True)


def _reduce_axis0(a: np.ndarray, k: int, ufunc: np.ufunc, identity: float) -> np.ndarray:
    lo, hi = _pixel_ranges(a.shape[0], k)
    bounds = np.unique(np.concatenate([lo, hi]))
    seg = ufunc.reduceat(a, bounds[:-1], axis=0)  # elementary segments (a partition)
    j = np.arange(len(bounds) - 1)
    s0, s1 = np.searchsorted(bounds, lo), np.searchsorted(bounds, hi)
    member = (j[None] >= s0[:, None]) & (j[None] < s1[:, None])  # (k, nseg)
    return ufunc.reduce(np.where(member[:, :, None], seg[None], identity), axis=1)


def block_reduce(a: np.ndarray, rows: int, cols: int, how: str) -> np.ndarray:
    """Reduce an ``h x w`` map to ``rows x cols``: ``"max"``/``"min"`` over overlapping pixels,
    ``"mean"`` area-weighted."""
    a = np.asarray(a, np.float32)
    if how == "mean":
        return (_weights(a.shape[0], rows) @ a.astype(np.float64) @ _weights(a.shape[1], cols).T).astype(np.float32)
    ufunc, ident = {"max": (np.maximum, -np.inf), "min": (np.minimum, np.inf)}[how]
    return _reduce_axis0(_reduce_axis0(a, rows, ufunc, ident).T, cols, ufunc, ident).T


def project_score_map(score_map: np.ndarray, rows: int, cols: int, threshold: float,
                      reduce: str) -> np.ndarray:
    """Obstacle matrix of a dense score map (FOMO-style, any ``h x w`` covering the frame).

    A cell is 1 when the ``max`` (or area-weighted ``mean``) of the scores inside it is
    ``>= threshold``.
    """
    rows, cols = check_grid_size(rows, cols)
    a = _check_map(score_map, "score_map")
    if reduce not in ("max", "mean"):
        raise InputError(f"score reduce must be 'max' or 'mean', got {reduce!r}")
    return block_reduce(a, rows, cols, reduce) >= threshold


def project_dense(obstacle_map: np.ndarray, rows: int, cols: int, threshold: float,
                  mode: str, share: float, valid: np.ndarray | None = None) -> np.ndarray:
    """Obstacle matrix of a dense obstacle-likelihood or nearness map (values in ``[0, 1]``).

    ``mode="share"``: cell = 1 when the area share of pixels ``>= threshold`` is positive and
    ``>= share``. ``mode="mean"``: cell = 1 when the area-weighted mean is ``>= threshold``.
    ``valid`` (optional ``h x w`` bool) removes pixels from the obstacle evidence (range mask).
    """
    rows, cols = check_grid_size(rows, cols)
    a = _check_map(obstacle_map, "obstacle map")
    if valid is not None and np.shape(valid) != a.shape:
        raise InputError(f"valid mask has shape {np.shape(valid)}, expected {a.shape}")
    if mode == "share":
        hit = a >= threshold
        if valid is not None:
            hit &= valid
        s = block_reduce(hit.astype(np.float32), rows, cols, "mean")
        return (s > 0) & (s >= share)
    if mode == "mean":
        if valid is not None:
            a = np.where(valid, a, 0.0)
        return block_reduce(a, rows, cols, "mean") >= threshold
    raise InputError(f"dense mode must be 'share' or 'mean', got {mode!r}")


def cell_nearest(metric_m: np.ndarray, mask: np.ndarray | None, rows: int, cols: int) -> np.ndarray:
    """Per cell, the smallest finite positive metric depth over the pixels in ``mask`` (``NaN`` = none)."""
    rows, cols = check_grid_size(rows, cols)
    d = np.asarray(metric_m, np.float32)
    if d.ndim != 2 or d.size == 0:
        raise InputError(f"metric depth must be a non-empty 2-D array, got shape {d.shape}")
    ok = np.isfinite(d) & (d > 0)
    if mask is not None:
        if np.shape(mask) != d.shape:
            raise InputError(f"mask has shape {np.shape(mask)}, expected {d.shape}")
        ok &= np.asarray(mask, bool)
    near = block_reduce(np.where(ok, d, np.inf), rows, cols, "min")
    near[~np.isfinite(near)] = np.nan
    return near.astype(np.float32)


def upsample_cells(cells: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour upsampling of an ``h x w`` map to frame ``shape`` (pixel centres)."""
    h, w = cells.shape
    ri = ((np.arange(shape[0]) + 0.5) * h / shape[0]).astype(np.int64)
    ci = ((np.arange(shape[1]) + 0.5) * w / shape[1]).astype(np.int64)
    return cells[np.minimum(ri, h - 1)[:, None], np.minimum(ci, w - 1)[None, :]]
