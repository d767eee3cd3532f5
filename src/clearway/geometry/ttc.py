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

import functools
import math

import numpy as np


def ttc_two_frames(dt_s: float, scale: float) -> float:
    """``TTC = dt / (s - 1)`` seconds for the size ratio ``s = size_now / size_before``; ``inf`` if ``s <= 1``."""
    if not dt_s > 0:
        raise ValueError(f"dt must be positive, got {dt_s}")
    return dt_s / (scale - 1.0) if scale > 1.0 else math.inf


@functools.lru_cache(maxsize=8)
def _pairs(w: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(w, k=1)


def _row_medians(values: np.ndarray) -> np.ndarray:
    """Median of the finite values of each row (NaN for a row without any), without ``nanmedian``'s cost."""
    t, w = values.shape
    srt = np.sort(values, axis=1).ravel()  # NaN sort last
    cnt = (values == values).sum(axis=1)
    base = np.arange(0, t * w, w)
    lo = base + (np.maximum(cnt, 1) - 1) // 2
    hi = base + np.minimum(cnt // 2, w - 1)
    med = 0.5 * (srt[lo] + srt[hi])
    med[cnt == 0] = np.nan
    return med


def batch_ttc(times: np.ndarray, values: np.ndarray, min_samples: int) -> np.ndarray:
    """TTC per row of ``(T, W)`` series (NaN-padded), as :func:`clearway.stereo.collision.time_to_collision`.

    Theil-Sen slope of ``values`` (here ``1/h``) over ``times``, intercept the median residual; TTC =
    the line's value at the last time / -slope; ``inf`` when not falling, ``NaN`` with too few samples.
    """
    t, y = np.asarray(times, np.float64), np.asarray(values, np.float64)
    i, j = _pairs(t.shape[1])
    full = not np.isnan(t).any()  # the steady state: every track has a full window
    with np.errstate(invalid="ignore", divide="ignore"):
        dt = t[:, j] - t[:, i]  # the pair slope is symmetric: any sample order (a ring buffer) will do
        slopes = (y[:, j] - y[:, i]) / dt
        if full and (dt != 0).all():
            p, w = slopes.shape[1], t.shape[1]
            srt = np.sort(slopes, axis=1)
            slope = 0.5 * (srt[:, (p - 1) // 2] + srt[:, p // 2])
            res = np.sort(y - slope[:, None] * t, axis=1)
            intercept = 0.5 * (res[:, (w - 1) // 2] + res[:, w // 2])
            t_last = t.max(axis=1)
        else:
            slopes[dt == 0] = np.nan
            slope = _row_medians(slopes)
            intercept = _row_medians(y - slope[:, None] * t)
            t_last = np.fmax.reduce(t, axis=1)
        latest = np.maximum(slope * t_last + intercept, 0.0)
        ttc = np.where(slope < 0, latest / -slope, np.inf)
    if full:
        return ttc if t.shape[1] >= max(2, min_samples) else np.full(len(t), np.nan)
    n = np.isfinite(t).sum(axis=1)
    return np.where((n >= max(2, min_samples)) & np.isfinite(slope), ttc, np.nan)


class ScaleTTC:
    """Per-track TTC from box heights; one :meth:`update` per frame.

    The last ``window`` samples of every track live in one ``(capacity, window)`` ring buffer, so all
    tracks are fitted in one :func:`batch_ttc` call (the Theil-Sen slope is symmetric in the sample
    order, so a ring needs no reordering). The buffer grows when more tracks are alive.
    """

    def __init__(self, window: int = 8, min_samples: int = 4, min_rate: float = 0.05, timeout_s: float = 2.0,
                 capacity: int = 64):
        self.window = int(window)
        self.min_samples = int(min_samples)
        self.min_rate = float(min_rate)
        self.timeout_s = float(timeout_s)
        self._capacity = int(capacity)
        self.reset()

    def reset(self) -> None:
        cap, w = self._capacity, self.window
        self._t = np.full((cap, w), np.nan)
        self._y = np.full((cap, w), np.nan)
        self._ptr = np.zeros(cap, np.int64)
        self._last = np.full(cap, -np.inf)  # time of the last sample written
        self._seen = np.full(cap, -np.inf)  # time the track was last seen
        self._slot: dict[int, int] = {}
        self._free = list(range(cap - 1, -1, -1))

    def _grow(self) -> None:
        cap, w = self._capacity, self.window
        self._t = np.vstack([self._t, np.full((cap, w), np.nan)])
        self._y = np.vstack([self._y, np.full((cap, w), np.nan)])
        self._ptr = np.concatenate([self._ptr, np.zeros(cap, np.int64)])
        self._last = np.concatenate([self._last, np.full(cap, -np.inf)])
        self._seen = np.concatenate([self._seen, np.full(cap, -np.inf)])
        self._free = list(range(2 * cap - 1, cap - 1, -1)) + self._free
        self._capacity = 2 * cap

    def update(self, track_ids: np.ndarray | None, heights_px: np.ndarray, timestamp: float,
               usable: np.ndarray | None = None) -> np.ndarray:
        """TTC seconds per object (``NaN`` unknown or untracked, ``inf`` not approaching)."""
        n = len(heights_px)
        out = np.full(n, np.nan)
        now = float(timestamp)
        if track_ids is None or n == 0:
            self._expire(now)
            return out
        idx, slots = [], []
        for k, tid in enumerate(np.asarray(track_ids).tolist()):
            if tid < 0:
                continue
            slot = self._slot.get(tid)
            if slot is None:
                if not self._free:
                    self._grow()
                slot = self._slot[tid] = self._free.pop()
            idx.append(k)
            slots.append(slot)
        if not slots:
            self._expire(now)
            return out
        idx_a, sl = np.array(idx), np.array(slots)
        self._seen[sl] = now
        h = np.asarray(heights_px, np.float64)[idx_a]
        ok = h > 1.0
        if usable is not None:
            ok &= np.asarray(usable, bool)[idx_a]
        w = sl[ok]
        if len(w):
            same = self._last[w] >= now  # a repeated timestamp replaces the sample
            pos = np.where(same, self._ptr[w] - 1, self._ptr[w]) % self.window
            self._t[w, pos] = now
            self._y[w, pos] = 1.0 / h[ok]
            self._ptr[w] = pos + 1
            self._last[w] = now
        ttc = batch_ttc(self._t[sl], self._y[sl], self.min_samples)
        if self.min_rate > 0:
            ttc = np.where(np.isfinite(ttc) & (ttc > 1.0 / self.min_rate), np.inf, ttc)
        out[idx_a] = ttc
        self._expire(now)
        return out

    def _expire(self, now: float) -> None:
        if not self._slot:
            return
        stale = [tid for tid, slot in self._slot.items() if now - self._seen[slot] > self.timeout_s] \
            if (now - self._seen[list(self._slot.values())] > self.timeout_s).any() else []
        for tid in stale:
            slot = self._slot.pop(tid)
            self._t[slot] = np.nan
            self._y[slot] = np.nan
            self._ptr[slot] = 0
            self._last[slot] = -np.inf
            self._seen[slot] = -np.inf
            self._free.append(slot)
