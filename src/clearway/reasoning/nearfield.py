"""Near-field blocking from dense metric depth: walls, doors, fences and parked things that no
detector names (docs/reasoning.md).

Input: metric depth ``H x W`` in metres (``DepthMap.metric_m``; ``NaN`` = unknown). The check
looks at a horizontal band of rows (``rows``, fractions of the height; default 0.35-0.65, the band
around the horizon of a level chest-height camera, where the floor itself is ~10 m or more away and
anything nearer is standing in the way) and splits it into the zones Left / Center / Right at
``zone_left`` / ``zone_right`` (fractions of the width, as :mod:`clearway.reasoning.zones`).

A zone is *blocked* when at least ``share`` of its band pixels with depth are nearer than
``range_m``. Defaults come from the walking-guidance rubric (``../shared/data/guidance/LABELS.md``):
an obstacle within ~2 m (``range_m`` = 2: the walker's next ~2 s at ~1 m/s) that covers at least a
quarter of the central third (``share`` = 0.25) blocks the way. A zone with fewer than
``min_valid`` of its pixels known claims nothing.

The proposal (key ``"nearfield"``): Center blocked -> turn to the side with the lower near share
when that side is free, else STOP; Center free -> no proposal.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..types import Action, Decision, ProposalKey, Severity
from .zones import zone_columns

RULE = ProposalKey.NEARFIELD.value


@dataclass(frozen=True)
class NearField:
    """Shares of near pixels per zone (``NaN`` = not enough depth) and the outcome."""

    left: float
    center: float
    right: float
    range_m: float
    share: float

    @property
    def blocked(self) -> bool:
        return bool(self.center >= self.share)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["blocked"] = self.blocked
        return {k: (None if isinstance(v, float) and v != v else (round(v, 4) if isinstance(v, float) else v))
                for k, v in d.items()}

    def proposal(self) -> Decision | None:
        """STOP / TURN_LEFT / TURN_RIGHT at severity WARNING when the centre is blocked, else ``None``."""
        if not self.blocked:
            return None
        why = (f"nearfield: {self.center:.0%} of the centre band nearer than {self.range_m:g} m "
               f">= {self.share:.0%}", f"left {self.left:.0%}, right {self.right:.0%}")
        free = [(s, a) for s, a in ((self.left, Action.TURN_LEFT), (self.right, Action.TURN_RIGHT))
                if s == s and s < self.share]
        if not free:
            return Decision(Action.STOP, "Path blocked. Stop.", why, Severity.WARNING, RULE)
        action = min(free, key=lambda x: x[0])[1]
        msg = "Obstacle ahead. Turn left." if action is Action.TURN_LEFT else "Obstacle ahead. Turn right."
        return Decision(action, msg, why, Severity.WARNING, RULE)


def near_shares(metric_m: np.ndarray, range_m: float, rows: tuple[float, float], zone_left: float,
                zone_right: float, min_valid: float = 0.5) -> tuple[float, float, float]:
    """``(left, center, right)`` share of known band pixels nearer than ``range_m`` (``NaN`` when under
    ``min_valid`` of a zone's pixels are known)."""
    z = np.asarray(metric_m, dtype=np.float32)
    if z.ndim != 2 or z.size == 0:
        from ..errors import InputError

        raise InputError(f"near-field check needs an HxW metric depth map, got shape {z.shape}")
    h, w = z.shape
    r1 = int(np.clip(rows[0], 0, 1) * h)
    r2 = max(int(np.ceil(np.clip(rows[1], 0, 1) * h)), r1 + 1)
    band = z[r1:r2]
    out = []
    for a, b in zone_columns(w, zone_left, zone_right):
        block = band[:, a:b]
        ok = np.isfinite(block) & (block > 0)
        n = int(ok.sum())
        out.append(float((block[ok] < range_m).sum()) / n if n and n >= min_valid * block.size else float("nan"))
    return out[0], out[1], out[2]


def nearfield_check(metric_m: np.ndarray, range_m: float, share: float, rows: tuple[float, float],
                    zone_left: float, zone_right: float) -> NearField:
    """The near-field check of one frame (see module doc)."""
    left, center, right = near_shares(metric_m, range_m, rows, zone_left, zone_right)
    return NearField(left, center, right, float(range_m), float(share))
