"""Numeric checks at every stage boundary: NaN or infinity where a number must be finite is a stage error.

Conventions checked (``clearway.types``): confidences and score/obstacle maps are finite and in
``[0, 1]``; metric distances and depths are ``NaN`` (unknown) or finite and positive, never
infinite, zero or negative; raw model outputs are finite. A failed check raises
:class:`NumericError` naming the field and how many values are bad; the pipeline records it as
the stage's error, drops the bad field so that no later stage reads it, and the frame's decision
becomes the safe STOP.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import InputError

FIELDS = ("detections", "depth", "disparity", "obstacle_map", "score_map", "grid_raw", "grid")
"""The per-frame fields of :class:`~clearway.types.FrameResult` that carry numbers."""


class NumericError(InputError):
    """A stage produced NaN / infinite / out-of-range numbers."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def _count(mask: np.ndarray) -> int:
    return int(np.count_nonzero(mask))


def check_finite(values: Any, field: str, *, lo: float | None = None, hi: float | None = None) -> None:
    """Every value finite (and within ``[lo, hi]`` when given); raises :class:`NumericError`."""
    a = np.asarray(values)
    if a.size == 0 or not np.issubdtype(a.dtype, np.floating):
        return
    bad = ~np.isfinite(a)
    if bad.any():
        raise NumericError(field, f"{_count(np.isnan(a))} NaN and {_count(np.isinf(a))} infinite value(s) "
                                  f"of {a.size}")
    if lo is not None and (a < lo).any():
        raise NumericError(field, f"{_count(a < lo)} value(s) below {lo:g} (min {float(a.min()):.4g})")
    if hi is not None and (a > hi).any():
        raise NumericError(field, f"{_count(a > hi)} value(s) above {hi:g} (max {float(a.max()):.4g})")


def check_distance(values: Any, field: str) -> None:
    """Metric distances: ``NaN`` = unknown is allowed; infinite, zero or negative values are not."""
    a = np.asarray(values)
    if a.size == 0:
        return
    a = a.astype(np.float64, copy=False)
    inf = np.isinf(a)
    if inf.any():
        raise NumericError(field, f"{_count(inf)} infinite value(s) of {a.size} (unknown must be NaN)")
    with np.errstate(invalid="ignore"):
        bad = a <= 0
    if bad.any():
        raise NumericError(field, f"{_count(bad)} value(s) <= 0 m (min {float(np.nanmin(a)):.4g})")


def check_outputs(outputs: Sequence[Any], what: str) -> None:
    """Raw model outputs: every floating-point tensor finite (a NaN output must not read as 'no objects')."""
    for k, out in enumerate(outputs):
        a = np.asarray(out)
        if a.size and np.issubdtype(a.dtype, np.floating) and not np.isfinite(a).all():
            raise NumericError(f"{what} output {k}", f"{_count(np.isnan(a))} NaN and {_count(np.isinf(a))} "
                                                     f"infinite value(s) of {a.size} {tuple(a.shape)}")


def check_field(result: Any, name: str) -> None:
    """Check one field of a :class:`~clearway.types.FrameResult` (``None`` passes)."""
    value = getattr(result, name)
    if value is None:
        return
    if name == "detections":
        check_finite(value.confidence, "detections.confidence", lo=0.0, hi=1.0)
        if value.distance_m is not None:
            check_distance(value.distance_m, "detections.distance_m")
    elif name == "depth":
        if value.metric_m is not None:
            check_distance(value.metric_m, "depth.metric_m")
        if value.uncertainty is not None:
            check_finite(value.uncertainty, "depth.uncertainty", lo=0.0)
    elif name == "disparity":
        check_finite(value.values[value.valid], "disparity.values (valid pixels)")
    elif name in ("obstacle_map", "score_map"):
        check_finite(value, name, lo=0.0, hi=1.0)
    elif name in ("grid_raw", "grid") and value.nearest_m is not None:
        check_distance(value.nearest_m, f"{name}.nearest_m")


def _identity(value: Any) -> tuple[int, ...]:
    # arrays a stage may replace inside an existing object (e.g. stereo fills detections.distance_m)
    parts = (value, getattr(value, "distance_m", None), getattr(value, "confidence", None),
             getattr(value, "metric_m", None), getattr(value, "nearest_m", None))
    return tuple(id(p) for p in parts)


def snapshot(result: Any) -> dict[str, tuple[int, ...]]:
    """Identity of every numeric field (and the arrays inside it), to find what a stage changed."""
    return {name: _identity(getattr(result, name)) for name in FIELDS}


def check_changed(result: Any, before: dict[str, tuple[int, ...]]) -> None:
    """Check the fields that differ from ``before``; a bad field is set to ``None`` and re-raised."""
    for name in FIELDS:
        if _identity(getattr(result, name)) != before.get(name):
            try:
                check_field(result, name)
            except NumericError:
                setattr(result, name, None)
                raise
