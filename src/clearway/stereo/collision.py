"""Forward-collision warning per object (seed 004 §2.3, openpilot-like debouncing).

Rules, per detected object with a metric distance ``Z`` (metres):

* safe following distance ``d_safe = v*t_r + v^2/(2a)`` (``v`` ego speed m/s, ``t_r`` reaction time s,
  ``a`` braking deceleration m/s^2) — the seed's "distance below the safety distance = red";
* time to collision ``TTC = Z / closing_speed`` where the closing speed is the negated robust
  (Theil-Sen) slope of the tracked object's distance over the last ``ttc_window`` frames; a receding
  or steady object has no TTC (``inf``);
* raw level: WARNING if ``Z < d_safe`` or ``TTC < ttc_warning_s``; CAUTION if
  ``Z < caution_factor*d_safe`` or ``TTC < ttc_caution_s``; else SAFE. Unknown distance -> no new
  distance sample (the track keeps its history), and the object's level is at least CAUTION
  ("distance unknown"): unknown is never safe.

Debouncing (per ``track_id``): a higher level is entered only after the raw level has reached it on
``hold_frames`` consecutive frames; a level is left only after ``hold_frames`` frames below its exit
thresholds, which are ``hysteresis`` (20 %) looser (``Z > (1+h)*d_safe``, ``TTC > (1+h)*ttc``); a
WARNING once entered stays at least ``cooldown_s`` (openpilot: TTC < 2.5 s held, 5 s between alerts),
so alerts are at least ``cooldown_s`` apart and never flicker. Untracked objects (``track_id`` -1
or none) get their raw level each frame, without TTC.

With monocular geometry (``clearway.geometry``): a tracked object's TTC is the smaller of the
distance-slope TTC and ``detections.data["ttc_s"]`` (TTC from the box's scale change), and an object
with ``data["in_path"] == 0`` (footprint outside the metric ego corridor) gives no evidence (raw
SAFE; the debouncing above still applies).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..config import CollisionConfig
from ..errors import InputError
from ..types import Detections, HazardWarning, WarningKind, WarningLevel

_RANK = {WarningLevel.SAFE: 0, WarningLevel.CAUTION: 1, WarningLevel.WARNING: 2}
_LEVELS = (WarningLevel.SAFE, WarningLevel.CAUTION, WarningLevel.WARNING)

def safe_distance(speed_mps: float, reaction_s: float, decel_mps2: float) -> float:
    """``d_safe = v*t_r + v^2/(2a)`` metres: distance covered while reacting plus braking distance."""
    if speed_mps < 0 or reaction_s < 0:
        raise InputError(f"speed and reaction time must be >= 0, got {speed_mps}, {reaction_s}")
    if not decel_mps2 > 0:
        raise InputError(f"deceleration must be positive, got {decel_mps2}")
    return speed_mps * reaction_s + speed_mps**2 / (2.0 * decel_mps2)


def theil_sen_slope(t: Sequence[float], y: Sequence[float]) -> float:
    """Median of pairwise slopes ``(y_j - y_i)/(t_j - t_i)``; robust to a few outliers. ``NaN`` if < 2 points."""
    t = np.asarray(t, np.float64)
    y = np.asarray(y, np.float64)
    i, j = np.triu_indices(len(t), k=1)
    dt = t[j] - t[i]
    ok = dt > 0
    if not ok.any():
        return float("nan")
    return float(np.median((y[j] - y[i])[ok] / dt[ok]))


def time_to_collision(times_s: Sequence[float], distances_m: Sequence[float], min_samples: int = 3) -> float:
    """TTC in seconds from a distance series: ``latest distance / closing speed``.

    The closing speed is the negated Theil-Sen slope; ``inf`` when the object is not approaching
    (slope >= 0), ``NaN`` when there are fewer than ``min_samples`` finite samples. The latest
    distance is the robust line's value at the last time (so one noisy sample does not dominate).
    """
    t = np.asarray(times_s, np.float64)
    d = np.asarray(distances_m, np.float64)
    ok = np.isfinite(t) & np.isfinite(d)
    t, d = t[ok], d[ok]
    if len(t) < max(2, min_samples):
        return float("nan")
    slope = theil_sen_slope(t, d)
    if not math.isfinite(slope):
        return float("nan")
    if slope >= 0:
        return float("inf")
    intercept = float(np.median(d - slope * t))
    latest = max(slope * t[-1] + intercept, 0.0)
    return latest / -slope


@dataclass
class _Track:
    times: deque = field(default_factory=deque)
    dists: deque = field(default_factory=deque)
    level: WarningLevel = WarningLevel.SAFE
    streak_up: int = 0
    streak_down: int = 0
    warning_since: float | None = None
    last_seen: float = 0.0


class CollisionMonitor:
    """Stateful collision warning over frames; one :meth:`update` per frame."""

    def __init__(self, config: CollisionConfig | None = None):
        self.config = config or CollisionConfig()
        self._tracks: dict[int, _Track] = {}

    def reset(self) -> None:
        self._tracks.clear()

    # ------------------------------------------------------------------ rules

    def raw_level(self, distance_m: float, ttc_s: float, d_safe: float, margin: float = 0.0) -> WarningLevel:
        """The undebounced level; ``margin`` loosens thresholds (used to test leaving a level)."""
        c = self.config
        k = 1.0 + margin
        z_ok = math.isfinite(distance_m)
        t_ok = math.isfinite(ttc_s)
        if (z_ok and d_safe > 0 and distance_m < d_safe * k) or (t_ok and ttc_s < c.ttc_warning_s * k):
            return WarningLevel.WARNING
        if (z_ok and d_safe > 0 and distance_m < c.caution_factor * d_safe * k) or \
                (t_ok and ttc_s < c.ttc_caution_s * k):
            return WarningLevel.CAUTION
        return WarningLevel.SAFE

    def _debounce(self, tr: _Track, distance: float, ttc: float, d_safe: float, now: float) -> WarningLevel:
        c = self.config
        raw = self.raw_level(distance, ttc, d_safe)
        # the level the object would keep with the looser exit thresholds
        keep = self.raw_level(distance, ttc, d_safe, margin=c.hysteresis)
        cur = _RANK[tr.level]
        if _RANK[raw] > cur:
            tr.streak_up += 1
            tr.streak_down = 0
            if tr.streak_up >= c.hold_frames:
                tr.level = raw
                tr.streak_up = 0
        elif _RANK[keep] < cur:
            tr.streak_down += 1
            tr.streak_up = 0
            latched = tr.level is WarningLevel.WARNING and tr.warning_since is not None \
                and now - tr.warning_since < c.cooldown_s
            if tr.streak_down >= c.hold_frames and not latched:
                tr.level = _LEVELS[max(_RANK[keep], _RANK[raw])]
                tr.streak_down = 0
        else:
            tr.streak_up = tr.streak_down = 0
        if tr.level is WarningLevel.WARNING:
            if tr.warning_since is None:
                tr.warning_since = now
        else:
            tr.warning_since = None
        return tr.level

    # ------------------------------------------------------------------ per frame

    def update(self, detections: Detections | None, timestamp: float,
               speed_mps: float | None = None) -> list[HazardWarning]:
        """Warnings (kind ``"collision"``) for every object of this frame, in detection order."""
        c = self.config
        if detections is None or len(detections) == 0:
            self._expire(timestamp)
            return []
        v = c.speed_mps if speed_mps is None else float(speed_mps)
        d_safe = safe_distance(v, c.reaction_s, c.decel_mps2)
        dist = detections.distance_m if detections.distance_m is not None else np.full(len(detections), np.nan)
        tids = detections.track_id if detections.track_id is not None else np.full(len(detections), -1)
        names = detections.class_name
        scale_ttc = detections.data.get("ttc_s")  # clearway.geometry: TTC from the box's scale change
        in_path = detections.data.get("in_path")  # clearway.geometry: 1 in the ego corridor, 0 not, -1 unknown
        sigma = detections.data.get("distance_sigma_m")  # stereo / geometry, metres
        out: list[HazardWarning] = []
        for i in range(len(detections)):
            z = float(dist[i])
            s_i = float(sigma[i]) if sigma is not None else math.nan
            # the near end of the distance's uncertainty is what must be outside the stopping distance
            z_near = max(z - c.distance_sigmas * s_i, 0.0) if math.isfinite(s_i) and math.isfinite(z) else z
            tid = int(tids[i])
            ttc = float("nan")
            # an object whose footprint is outside the metric ego corridor is no collision threat
            off_path = in_path is not None and int(in_path[i]) == 0
            if tid >= 0:
                tr = self._tracks.setdefault(tid, _Track())
                tr.last_seen = timestamp
                if math.isfinite(z):
                    tr.times.append(timestamp)
                    tr.dists.append(z)
                    while len(tr.times) > c.ttc_window:
                        tr.times.popleft()
                        tr.dists.popleft()
                ttc = time_to_collision(tr.times, tr.dists, c.ttc_min_samples)
                if scale_ttc is not None and math.isfinite(float(scale_ttc[i])):
                    ttc = min(ttc, float(scale_ttc[i])) if not math.isnan(ttc) else float(scale_ttc[i])
                level = self._debounce(tr, math.nan if off_path else z_near, math.nan if off_path else ttc, d_safe,
                                       timestamp)
            else:
                level = WarningLevel.SAFE if off_path else self.raw_level(z_near, ttc, d_safe)
            if not off_path and not math.isfinite(z) and level is WarningLevel.SAFE:
                level = WarningLevel.CAUTION  # unknown distance is never safe
            out.append(HazardWarning(
                kind=WarningKind.COLLISION, level=level, message=_message(str(names[i]), level, z, ttc),
                object_index=i, track_id=tid if tid >= 0 else None,
                distance_m=z if math.isfinite(z) else None,
                ttc_s=ttc if math.isfinite(ttc) else None))
        self._expire(timestamp)
        return out

    def _expire(self, now: float) -> None:
        for tid in [t for t, tr in self._tracks.items() if now - tr.last_seen > self.config.track_timeout_s]:
            del self._tracks[tid]


def _message(name: str, level: WarningLevel, z: float, ttc: float) -> str:
    where = f"{z:.1f} m" if math.isfinite(z) else "distance unknown"
    when = f", {ttc:.1f} s to collision" if math.isfinite(ttc) else ""
    prefix = {WarningLevel.SAFE: "", WarningLevel.CAUTION: "Caution: ", WarningLevel.WARNING: "Collision warning: "}
    return f"{prefix[level]}{name} {where}{when}"
