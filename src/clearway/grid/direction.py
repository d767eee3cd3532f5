"""Grid-based direction decision (seed 000 §VI future work: "turn left, move forward").

Rule (all parameters in :class:`~clearway.config.GridConfig`):

1. Look at the lowest ``near_rows`` rows of the smoothed grid (the near field; default
   ``ceil(rows / 2)``). Row weights grow linearly towards the bottom (1, 2, ..., near_rows),
   so a near obstacle costs more than a farther one.
2. Column cost = weighted share of occupied cells in that band, in ``[0, 1]``.
3. A corridor is ``corridor`` adjacent columns (default ``max(1, round(cols / 4))``); its
   cost is the mean of its column costs. The centre corridor is the centred one (one
   column wider when the parities of ``cols`` and ``corridor`` differ).
4. FORWARD when the centre corridor costs ``<= forward_cost``. Otherwise the cheapest
   off-centre corridor wins (ties: nearer the centre, then the emptier half, then left):
   TURN_LEFT / TURN_RIGHT by its side when it costs ``<= stop_cost`` and less than the
   centre; else STOP (no free corridor).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..types import Action, Decision, ObstacleGrid, ProposalKey, Severity

RULE = ProposalKey.GRID_DIRECTION.value


def _fmt_cols(a: int, b: int) -> str:
    return f"col {a}" if a == b else f"cols {a}-{b}"


def decide_direction(grid: ObstacleGrid | np.ndarray, near_rows: int | None, corridor: int | None,
                     forward_cost: float, stop_cost: float) -> Decision:
    """FORWARD / TURN_LEFT / TURN_RIGHT / STOP from a (smoothed) grid by free-corridor analysis."""
    nearest = grid.nearest_m if isinstance(grid, ObstacleGrid) else None
    occ = np.asarray(grid.occupancy if isinstance(grid, ObstacleGrid) else grid, bool)
    if occ.ndim != 2 or occ.size == 0:
        raise InputError(f"grid must be a non-empty 2-D array, got shape {occ.shape}")
    rows, cols = occ.shape
    band = math.ceil(rows / 2) if near_rows is None else int(near_rows)
    k = max(1, round(cols / 4)) if corridor is None else int(corridor)
    if not 1 <= band <= rows:
        raise InputError(f"direction near_rows must be in 1..{rows}, got {band}")
    if not 1 <= k <= cols:
        raise InputError(f"direction corridor must be in 1..{cols}, got {k}")
    w = np.arange(1, band + 1, dtype=np.float64)
    col_cost = (w @ occ[rows - band:]) / w.sum()
    win = np.convolve(col_cost, np.ones(k) / k, mode="valid")  # corridor starting at column s
    centre = (cols - 1) / 2
    kc = k if (cols - k) % 2 == 0 else min(cols, k + 1)
    c0 = (cols - kc) // 2
    centre_cost = float(col_cost[c0:c0 + kc].mean())
    reasons = [f"near band = bottom {band} rows (weights 1..{band}), corridor {k} cols",
               f"centre {_fmt_cols(c0, c0 + kc - 1)} cost {centre_cost:.2f}"]
    if nearest is not None:
        near = nearest[rows - band:, c0:c0 + kc]
        if np.isfinite(near).any():
            reasons.append(f"nearest in centre {float(np.nanmin(near)):.2f} m")
    if centre_cost <= forward_cost:
        return Decision(Action.FORWARD, "Path clear.", (*reasons, f"centre cost <= {forward_cost:g}"),
                        Severity.INFO, RULE)
    mid = np.arange(len(win)) + (k - 1) / 2
    off = np.flatnonzero(mid != centre)
    if len(off):
        left_half, right_half = col_cost[: cols // 2].sum(), col_cost[(cols + 1) // 2:].sum()
        half = np.where(mid[off] < centre, left_half, right_half)
        order = np.lexsort((mid[off] > centre, half, np.abs(mid[off] - centre), win[off]))
        best = int(off[order[0]])
        best_cost = float(win[best])
        side = Action.TURN_LEFT if mid[best] < centre else Action.TURN_RIGHT
        reasons.append(f"best side corridor {_fmt_cols(best, best + k - 1)} cost {best_cost:.2f}")
        if best_cost <= stop_cost and best_cost < centre_cost:
            word = "left" if side is Action.TURN_LEFT else "right"
            return Decision(side, f"Obstacle ahead, turn {word}.", tuple(reasons), Severity.WARNING, RULE)
    reasons.append(f"no corridor cheaper than the centre with cost <= {stop_cost:g}")
    return Decision(Action.STOP, "Stop, no free path.", tuple(reasons), Severity.CRITICAL, RULE)
