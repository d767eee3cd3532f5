"""Combine independent distance estimates weighted by their uncertainties.

Each estimate is ``(Z, sigma)`` in metres per object (``NaN`` = not available). Two estimates are
*consistent* when ``|Z_i - Z_j| <= 3 sqrt(s_i^2 + s_j^2)``. Per object:

* all available estimates consistent: the inverse-variance mean ``Z = sum(Z_i/s_i^2) / sum(1/s_i^2)``,
  ``sigma = 1/sqrt(sum 1/s_i^2)``;
* a conflict with a majority (e.g. ground contact and size prior agree, a depth model trained indoors
  does not): the estimates consistent with the best-supported one are combined, the others dropped
  (ties go to the nearer estimate);
* a conflict without a majority (two estimates that disagree): the **nearer** one, its sigma widened to
  half the spread (unknown is never safe, so a conflict resolves towards *near*).

``conflict`` flags the objects where an estimate was dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

CONFLICT_SIGMAS = 3.0


def combine_one(z: Sequence[float], s: Sequence[float]) -> tuple[float, float, bool]:
    """The rule above for one object: ``(Z, sigma, conflict)`` from its estimates (NaN = absent)."""
    est = [(zi, si) for zi, si in zip(z, s) if zi == zi and si == si and zi > 0 and si > 0 and zi != math.inf]
    if not est:
        return math.nan, math.nan, False
    if len(est) == 1:
        return est[0][0], est[0][1], False
    if len(est) == 2:  # the common case, written out
        (z1, s1), (z2, s2) = est
        if abs(z1 - z2) <= CONFLICT_SIGMAS * math.sqrt(s1 * s1 + s2 * s2):
            w1, w2 = 1.0 / (s1 * s1), 1.0 / (s2 * s2)
            return (w1 * z1 + w2 * z2) / (w1 + w2), 1.0 / math.sqrt(w1 + w2), False
        zn, sn = (z1, s1) if z1 <= z2 else (z2, s2)
        return zn, max(sn, abs(z1 - z2) / 2.0), True
    if len(est) > 1:
        k = CONFLICT_SIGMAS
        cons = [[abs(zi - zj) <= k * math.sqrt(si * si + sj * sj) for zj, sj in est] for zi, si in est]
        support = [sum(row) for row in cons]
        if min(support) < len(est):  # some pair disagrees
            best = max(range(len(est)), key=lambda i: (support[i], -est[i][0]))
            if support[best] == 1:  # no majority: the nearest, sigma widened to half the spread
                zn, sn = min(est)
                return zn, max(sn, (max(e[0] for e in est) - zn) / 2.0), True
            est = [e for e, ok in zip(est, cons[best]) if ok]
            conflict = True
        else:
            conflict = False
    else:
        conflict = False
    w = [1.0 / (si * si) for _, si in est]
    wsum = sum(w)
    return sum(wi * zi for wi, (zi, _) in zip(w, est)) / wsum, 1.0 / math.sqrt(wsum), conflict


def combine(estimates: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Z, sigma, conflict)``: per-object combined distance, its sigma and a conflict flag.

    Objects with no estimate get ``NaN`` for both. (A loop over objects: for the 1-50 objects of a
    frame, scalar maths is several times faster than numpy's per-call overhead.)
    """
    if not estimates:
        raise ValueError("combine needs at least one estimate")
    zs = [np.asarray(e[0], np.float64).tolist() for e in estimates]
    ss = [np.asarray(e[1], np.float64).tolist() for e in estimates]
    out = [combine_one(zi, si) for zi, si in zip(zip(*zs), zip(*ss))]
    if not out:
        return np.zeros(0), np.zeros(0), np.zeros(0, bool)
    z, s, c = zip(*out)
    return np.array(z, np.float64), np.array(s, np.float64), np.array(c, bool)
