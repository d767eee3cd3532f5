"""Temporal smoothing of obstacle grids by majority vote (seed 000 §III-D, Table I).

The smoother keeps the last ``N`` grids. For every cell it counts how often the cell was
occupied in the buffer and outputs 1 when ``count >= T`` with the dynamic threshold
``T = floor(len(buffer) / 2) + 1`` (so ``T`` grows while the buffer fills, exactly as
Table I). :meth:`TemporalSmoother.reset` empties the buffer (e.g. on a source change).

Cost per frame is O(cells), never a re-sum of the buffer. For ``N <= 8`` the buffer is
stored transposed, as one N-bit shift register per cell (``uint8``; bit 0 = newest grid):
pushing a grid is a shift and an OR, and ``count >= T`` is one lookup of a 256-entry table.
For larger ``N`` a ring of grids and a running per-cell count (``+ newest - oldest``) is used.
Both give identical outputs (tested against a brute-force majority over the window).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def threshold(length: int) -> int:
    """The dynamic majority threshold ``floor(length / 2) + 1``."""
    return length // 2 + 1


class TemporalSmoother:
    """Majority vote over the last ``n`` ``rows x cols`` bool grids."""

    def __init__(self, rows: int, cols: int, n: int, method: str = "auto"):
        """``method``: ``"auto"`` (shift registers when ``n <= 8``), ``"shift"`` or ``"counts"``."""
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise InputError(f"smoothing window must be an integer >= 1, got {n!r}")
        if method not in ("auto", "shift", "counts") or (method == "shift" and n > 8):
            raise InputError(f"smoothing method must be 'auto', 'counts' or 'shift' (n <= 8), got {method!r}")
        self.rows, self.cols, self.n = int(rows), int(cols), int(n)
        self._shape = (self.rows, self.cols)
        self._shift = method == "shift" or (method == "auto" and self.n <= 8)
        if self._shift:
            codes = np.arange(256)
            self._luts = [None] + [
                np.array([bin(v & ((1 << ln) - 1)).count("1") >= threshold(ln) for v in codes], bool)
                for ln in range(1, self.n + 1)
            ]
        self.reset()

    def reset(self) -> None:
        """Empty the buffer."""
        self.length = 0
        if self._shift:
            self._hist = np.zeros((self.rows, self.cols), np.uint8)
        else:
            self._ring = np.zeros((self.n, self.rows, self.cols), bool)
            self._count = np.zeros((self.rows, self.cols), np.int32)
            self._pos = 0

    @property
    def threshold(self) -> int:
        """The threshold that applied to the last output (``T`` of Table I)."""
        return threshold(self.length)

    @property
    def counts(self) -> np.ndarray:
        """Per-cell occupied count over the current buffer."""
        if self._shift:
            mask = (1 << self.length) - 1
            return np.array([bin(int(v) & mask).count("1") for v in self._hist.ravel()]).reshape(self.rows, self.cols)
        return self._count.copy()

    def buffer(self) -> list[np.ndarray]:
        """The buffered grids, oldest first (copies)."""
        if self._shift:
            return [((self._hist >> k) & 1).astype(bool) for k in range(self.length - 1, -1, -1)]
        idx = [(self._pos - self.length + i) % self.n for i in range(self.length)]
        return [self._ring[i].copy() for i in idx]

    def update(self, grid: np.ndarray) -> np.ndarray:
        """Push ``grid`` (``rows x cols`` bool) and return the smoothed grid (new array)."""
        if grid.shape != self._shape:
            raise InputError(f"grid has shape {grid.shape}, smoother expects {(self.rows, self.cols)}")
        if grid.dtype != bool:
            grid = np.asarray(grid, bool)
        if self.length < self.n:
            self.length += 1
        if self._shift:
            h = self._hist
            np.add(h, h, out=h)  # shift the registers left by one (uint8 wraps: the oldest bit leaves)
            np.bitwise_or(h, grid.view(np.uint8), out=h)  # the same bytes, without a bool -> uint8 cast
            return self._luts[self.length].take(h)
        slot = self._ring[self._pos]
        np.subtract(self._count, slot, out=self._count)  # the oldest grid leaves (zeros while filling)
        np.copyto(slot, grid)
        np.add(self._count, grid, out=self._count)
        self._pos = (self._pos + 1) % self.n
        return self._count >= threshold(self.length)
