"""Micro-benchmarks of the grid (target: 20 boxes onto 6x8 + smoothing < 10 us median).

Run: ``python -c "from clearway.bench.micro import grid as b; [print(r) for r in b.run()]"``.
The 10 us target is absolute, and at this size the time is numpy's per-call overhead, so the
``grid.calibration`` row times one small numpy call on the same host (the project + smooth row
says how many such calls it costs). Two baselines, measured in the same call:

* a **plain per-cell loop** (:func:`loop_project`: cells x boxes, four comparisons, stop at the
  first overlapping box) with a per-cell Python majority vote (:class:`ReferenceSmoother`);
* a **numpy broadcast** (:func:`broadcast_project`: ``(N, rows, cols)`` overlap test, ``any``).

``grid.project <N> boxes <rows>x<cols>`` rows sweep the sizes; their target is the broadcast's
median (never slower than it). :func:`reference_project` (``any`` over ``min``/``max``
generators) is kept as the readable statement of the rule the tests compare against; it is
about 5x slower than the plain loop, so it is no baseline for speed.
"""

from __future__ import annotations

import numpy as np

from ...config import GridConfig
from ...grid.projection import cell_edges, project_boxes, project_dense, project_score_map
from ...grid.smoothing import TemporalSmoother
from ...grid.wire import encode_message, pack_grid
from ...timing import BenchRow, measure

TARGET_MS = 0.010  # 10 microseconds


def reference_project(xyxy, image_size, rows: int, cols: int) -> list[list[bool]]:
    """Per-cell Python reference of the box rule: positive-area overlap, clipped implicitly."""
    w, h = image_size
    ex, ey = cell_edges(w, cols).tolist(), cell_edges(h, rows).tolist()
    boxes = [b for b in np.asarray(xyxy, np.float64).tolist() if b[2] > b[0] and b[3] > b[1]]
    return [[any(min(b[2], ex[c + 1]) - max(b[0], ex[c]) > 0 and min(b[3], ey[r + 1]) - max(b[1], ey[r]) > 0
                 for b in boxes) for c in range(cols)] for r in range(rows)]


def loop_project(xyxy, image_size, rows: int, cols: int) -> list[list[bool]]:
    """Plain per-cell loop of the box rule (positive-area overlap): the first overlapping box sets the cell."""
    w, h = image_size
    ex, ey = cell_edges(w, cols).tolist(), cell_edges(h, rows).tolist()
    boxes = [b for b in np.asarray(xyxy, np.float64).tolist() if b[2] > b[0] and b[3] > b[1]]
    out = [[False] * cols for _ in range(rows)]
    for r in range(rows):
        y_lo, y_hi = ey[r], ey[r + 1]
        for c in range(cols):
            x_lo, x_hi = ex[c], ex[c + 1]
            for x1, y1, x2, y2 in boxes:
                if x1 < x_hi and x2 > x_lo and y1 < y_hi and y2 > y_lo:
                    out[r][c] = True
                    break
    return out


def broadcast_project(xyxy: np.ndarray, image_size, rows: int, cols: int) -> np.ndarray:
    """Plain numpy broadcast of the box rule: ``(N, rows, cols)`` overlaps, ``any`` over the boxes."""
    w, h = image_size
    b = np.asarray(xyxy, np.float64)
    b = b[(b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])]
    ex, ey = cell_edges(w, cols), cell_edges(h, rows)
    cx = (b[:, 0:1] < ex[1:]) & (b[:, 2:3] > ex[:-1])
    ry = (b[:, 1:2] < ey[1:]) & (b[:, 3:4] > ey[:-1])
    return (ry[:, :, None] & cx[:, None, :]).any(axis=0)


SWEEP = ((20, 6, 8), (200, 6, 8), (1000, 6, 8), (20, 48, 64), (200, 24, 32), (1000, 48, 64))
"""``(boxes, rows, cols)`` of the projection sweep (1000 boxes on 48x64 is where BLAS threads hurt)."""


class ReferenceSmoother:
    """Per-cell Python reference of Table I: keep the last n grids, re-count every cell."""

    def __init__(self, n: int = 5):
        self.n, self.buf = n, []

    def update(self, grid):
        self.buf = ([*self.buf, grid])[-self.n:]
        t = len(self.buf) // 2 + 1
        return [[sum(g[r][c] for g in self.buf) >= t for c in range(len(grid[0]))] for r in range(len(grid))]


def sample_boxes(n: int = 20, size=(640, 480), seed: int = 0) -> np.ndarray:
    """``n`` random float32 boxes, some reaching outside the frame."""
    rng = np.random.default_rng(seed)
    w, h = size
    x1, y1 = rng.uniform(-0.1 * w, w, n), rng.uniform(-0.1 * h, h, n)
    bw, bh = rng.uniform(4, 0.35 * w, n), rng.uniform(4, 0.35 * h, n)
    return np.stack([x1, y1, x1 + bw, y1 + bh], axis=1).astype(np.float32)


def _sweep(quick: bool) -> list[BenchRow]:
    size, out, mo = (640, 480), [], GridConfig().min_overlap
    for n, rows, cols in SWEEP:
        boxes = sample_boxes(n, size, seed=n)
        ours = project_boxes(boxes, size, rows, cols, mo)
        assert (ours == broadcast_project(boxes, size, rows, cols)).all()
        assert (ours == np.array(loop_project(boxes, size, rows, cols))).all()
        runs = max(20, (200 if quick else 2000) * 20 // n)
        st = measure(lambda b=boxes, r=rows, c=cols: project_boxes(b, size, r, c, mo), runs=runs, warmup=20)
        bc = measure(lambda b=boxes, r=rows, c=cols: broadcast_project(b, size, r, c), runs=runs, warmup=20)
        loop = measure(lambda b=boxes, r=rows, c=cols: loop_project(b, size, r, c), runs=max(3, runs // 50), warmup=1)
        out.append(BenchRow(f"grid.project {n} boxes {rows}x{cols}", st, baseline="numpy broadcast",
                            ratio=bc.median / st.median, target_ms=bc.median,
                            note=f"broadcast {bc.median * 1e3:.1f} us, plain per-cell loop {loop.median * 1e3:.1f} us "
                                 f"({loop.median / st.median:.1f}x); target: not slower than the broadcast"))
    return out


def numpy_call_cost(runs: int):
    """Time of one small numpy call on this host (an in-place add on a 6x8 uint8 grid), 50 per sample."""
    a = np.zeros((6, 8), np.uint8)
    return measure(lambda: np.add(a, a, out=a), runs=max(100, runs // 20), warmup=100, inner=50)


def run(quick: bool = False) -> list[BenchRow]:
    runs = 2000 if quick else 20000
    gc = GridConfig()
    size, rows, cols, n = (640, 480), gc.rows, gc.cols, gc.smoothing_n
    boxes = sample_boxes(20, size)
    sm = TemporalSmoother(rows, cols, n)
    loop_sm, bc_sm, ref_sm = ReferenceSmoother(n), TemporalSmoother(rows, cols, n), ReferenceSmoother(n)

    def fast() -> np.ndarray:
        return sm.update(project_boxes(boxes, size, rows, cols, gc.min_overlap))

    def loop():
        return loop_sm.update(loop_project(boxes, size, rows, cols))

    def broadcast() -> np.ndarray:
        return bc_sm.update(broadcast_project(boxes, size, rows, cols))

    def old_reference():
        return ref_sm.update(reference_project(boxes, size, rows, cols))

    assert (np.array(loop()) == fast()).all() and (broadcast() == fast()).all()
    assert (np.array(old_reference()) == fast()).all()
    base = measure(loop, runs=max(50, runs // 20), warmup=5)
    bc = measure(broadcast, runs=runs // 4, warmup=50)
    ref = measure(old_reference, runs=max(50, runs // 100), warmup=5)
    st = measure(fast, runs=runs, warmup=500)
    call = numpy_call_cost(runs)
    rows_out = [BenchRow("grid.project+smooth 20 boxes 6x8", st, baseline="plain per-cell loop + Python vote",
                         ratio=base.median / st.median, target_ms=TARGET_MS,
                         note=f"loop {base.median * 1e3:.1f} us; numpy broadcast + smoother {bc.median * 1e3:.1f} us "
                              f"({bc.median / st.median:.1f}x); the any()/min/max reference {ref.median * 1e3:.1f} us; "
                              f"{st.median / call.median:.0f}x this host's smallest numpy call; "
                              "seed 000 Table II desktop 0.11 + ~0.01 ms"),
                BenchRow("grid.calibration one small numpy call", call,
                         note="np.add(a, a, out=a) on a 6x8 uint8 grid: the host's per-call cost, the unit that "
                              "the absolute 10 us target is made of")]
    rows_out += _sweep(quick)
    g = project_boxes(boxes, size, rows, cols, gc.min_overlap)
    rows_out.append(BenchRow("grid.smooth 6x8 N=5", measure(lambda: sm.update(g), runs=runs, warmup=500)))
    rows_out.append(BenchRow("grid.project 20 boxes 6x8 min_overlap=0.25",
                             measure(lambda: project_boxes(boxes, size, rows, cols, 0.25), runs=runs // 4, warmup=50)))
    fomo = np.random.default_rng(1).random((12, 12)).astype(np.float32)
    rows_out.append(BenchRow("grid.project score map 12x12 -> 6x8",
                             measure(lambda: project_score_map(fomo, rows, cols, gc.score_threshold, gc.score_reduce),
                                     runs=runs // 4, warmup=50)))
    dense = np.random.default_rng(2).random((480, 640)).astype(np.float32)
    rows_out.append(BenchRow("grid.project dense 640x480 -> 6x8 (share)",
                             measure(lambda: project_dense(dense, rows, cols, gc.dense_threshold, gc.dense_mode,
                                                           gc.dense_share), runs=50 if quick else 200, warmup=5)))
    from ...types import ObstacleGrid

    og = ObstacleGrid(g)
    rows_out.append(BenchRow("grid.pack 6x8", measure(lambda: pack_grid(g), runs=runs // 4, warmup=50)))
    rows_out.append(BenchRow("grid.encode_message 6x8", measure(lambda: encode_message(og, 7), runs=runs // 4,
                                                                 warmup=50)))
    from ...grid.wire import LinkEncoder

    signed = LinkEncoder(key=bytes(32))
    rows_out.append(BenchRow("grid.LinkEncoder.encode 6x8 + HMAC", measure(lambda: signed.encode(og, 7),
                                                                            runs=runs // 4, warmup=50)))
    return rows_out
