"""Micro-benchmarks of the grid (target: 20 boxes onto 6x8 + smoothing < 10 us median).

Run: ``python -c "from clearway.bench.micro import grid as b; [print(r) for r in b.run()]"``.
The baseline is a straightforward per-cell Python reference (loops over cells and boxes,
a Python list buffer re-counted each frame), measured in the same call.
"""

from __future__ import annotations

import numpy as np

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


def run(quick: bool = False) -> list[BenchRow]:
    runs = 2000 if quick else 20000
    size, rows, cols = (640, 480), 6, 8
    boxes = sample_boxes(20, size)
    sm = TemporalSmoother(rows, cols, 5)
    ref_sm = ReferenceSmoother(5)

    def fast() -> np.ndarray:
        return sm.update(project_boxes(boxes, size, rows, cols))

    def slow():
        return ref_sm.update(reference_project(boxes, size, rows, cols))

    assert (np.array(slow()) == fast()).all()
    base = measure(slow, runs=max(50, runs // 100), warmup=5)
    st = measure(fast, runs=runs, warmup=500)
    rows_out = [BenchRow("grid.project+smooth 20 boxes 6x8", st, baseline="per-cell Python reference",
                         ratio=base.median / st.median, target_ms=TARGET_MS,
                         note=f"reference median {base.median * 1e3:.1f} us; "
                              "seed 000 Table II desktop 0.11 + ~0.01 ms")]
    rows_out.append(BenchRow("grid.project 20 boxes 6x8", measure(lambda: project_boxes(boxes, size, rows, cols),
                                                                   runs=runs, warmup=500)))
    g = project_boxes(boxes, size, rows, cols)
    rows_out.append(BenchRow("grid.smooth 6x8 N=5", measure(lambda: sm.update(g), runs=runs, warmup=500)))
    rows_out.append(BenchRow("grid.project 20 boxes 6x8 min_overlap=0.25",
                             measure(lambda: project_boxes(boxes, size, rows, cols, 0.25), runs=runs // 4, warmup=50)))
    fomo = np.random.default_rng(1).random((12, 12)).astype(np.float32)
    rows_out.append(BenchRow("grid.project score map 12x12 -> 6x8",
                             measure(lambda: project_score_map(fomo, rows, cols), runs=runs // 4, warmup=50)))
    dense = np.random.default_rng(2).random((480, 640)).astype(np.float32)
    rows_out.append(BenchRow("grid.project dense 640x480 -> 6x8 (share)",
                             measure(lambda: project_dense(dense, rows, cols), runs=50 if quick else 200, warmup=5)))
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
