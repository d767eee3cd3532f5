"""Time to collision from the scale change of tracked boxes (no distance needed).

For an object approaching at a constant closing speed ``v`` its image height is ``h = f H / Z``, so
``1/h`` is proportional to ``Z`` and falls linearly in time. TTC is ``Z / v = (1/h) / -(d(1/h)/dt)``;
for two frames with scale ratio ``s = h_2 / h_1`` this is exactly ``TTC = dt / (s - 1)`` (the classic
formula), and it does not depend on the object's size or the focal length (scale invariant). Over a
window the slope is the robust Theil-Sen fit of :func:`clearway.stereo.collision.time_to_collision`,
which smooths detector jitter.

The box **height** is used: a car's width changes when it turns or is seen from the side, its height
does not; a box touching the frame border is truncated and not used. A track whose ``1/h`` does not
fall faster than ``min_rate * (1/h)`` per second (TTC above ``1/min_rate`` s) gets ``inf`` (not
approaching); fewer than ``min_samples`` usable frames give ``NaN`` (unknown).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..stereo.collision import time_to_collision


def ttc_two_frames(dt_s: float, scale: float) -> float:
    """``TTC = dt / (s - 1)`` seconds for the size ratio ``s = size_now / size_before``; ``inf`` if ``s <= 1``."""
    if not dt_s > 0:
        raise ValueError(f"dt must be positive, got {dt_s}")
    return dt_s / (scale - 1.0) if scale > 1.0 else math.inf


class ScaleTTC:
    """Per-track TTC from box heights; one :meth:`update` per frame."""

    def __init__(self, window: int = 8, min_samples: int = 4, min_rate: float = 0.05, timeout_s: float = 2.0):
        self.window = int(window)
        self.min_samples = int(min_samples)
        self.min_rate = float(min_rate)
        self.timeout_s = float(timeout_s)
        self._tracks: dict[int, tuple[deque, deque, list]] = {}

    def reset(self) -> None:
        self._tracks.clear()

    def update(self, track_ids: np.ndarray | None, heights_px: np.ndarray, timestamp: float,
               usable: np.ndarray | None = None) -> np.ndarray:
        """TTC seconds per object (``NaN`` unknown or untracked, ``inf`` not approaching)."""
        n = len(heights_px)
        out = np.full(n, np.nan)
        if track_ids is None:
            self._expire(timestamp)
            return out
        for i in range(n):
            tid = int(track_ids[i])
            if tid < 0:
                continue
            times, inv, seen = self._tracks.setdefault(tid, (deque(maxlen=self.window), deque(maxlen=self.window),
                                                             [timestamp]))
            seen[0] = timestamp
            h = float(heights_px[i])
            if (usable is None or usable[i]) and h > 1.0:
                if times and timestamp <= times[-1]:
                    times.pop()
                    inv.pop()
                times.append(float(timestamp))
                inv.append(1.0 / h)
            out[i] = self._ttc(times, inv)
        self._expire(timestamp)
        return out

    def _ttc(self, times: deque, inv: deque) -> float:
        if len(times) < self.min_samples:
            return math.nan
        ttc = time_to_collision(list(times), list(inv), self.min_samples)
        if math.isfinite(ttc) and self.min_rate > 0 and ttc > 1.0 / self.min_rate:
            return math.inf
        return ttc

    def _expire(self, now: float) -> None:
        for tid in [t for t, v in self._tracks.items() if now - v[2][0] > self.timeout_s]:
            del self._tracks[tid]
