"""Measurement helpers shared by ``clearway bench`` and the micro-benchmarks.

Times are wall-clock milliseconds from ``time.perf_counter``. Every benchmark
warms up first, then measures many runs and reports the median and spread;
speed claims are ratios against a baseline measured in the same run.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Stats:
    """Summary of repeated timings, milliseconds."""

    n: int
    median: float
    mean: float
    std: float
    p95: float
    min: float
    max: float

    @classmethod
    def of(cls, samples_ms: Sequence[float]) -> Stats:
        a = np.asarray(samples_ms, dtype=np.float64)
        if a.size == 0:
            nan = float("nan")
            return cls(0, nan, nan, nan, nan, nan, nan)
        return cls(
            n=int(a.size),
            median=float(np.median(a)),
            mean=float(a.mean()),
            std=float(a.std(ddof=1)) if a.size > 1 else 0.0,
            p95=float(np.percentile(a, 95)),
            min=float(a.min()),
            max=float(a.max()),
        )

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def measure(fn: Callable[[], object], runs: int = 400, warmup: int = 20, warmup_s: float = 0.0,
            inner: int = 1) -> Stats:
    """Time ``fn()``: ``warmup`` calls (and at least ``warmup_s`` seconds), then ``runs`` timed samples.

    ``inner`` > 1 times that many calls per sample and divides, for sub-microsecond functions.
    """
    t_end = time.perf_counter() + warmup_s
    i = 0
    while i < warmup or time.perf_counter() < t_end:
        fn()
        i += 1
    samples = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter() - t0) * 1e3 / inner)
    return Stats.of(samples)


@dataclass
class BenchRow:
    """One line of a benchmark table: a named measurement, optionally against a baseline.

    ``ratio`` is ``baseline.median / stats.median`` (how many times faster than the baseline),
    measured in the same run; ``target_ms`` is the speed target, if any.
    """

    name: str
    stats: Stats
    baseline: str | None = None
    ratio: float | None = None
    target_ms: float | None = None
    note: str = ""

    @property
    def meets_target(self) -> bool | None:
        return None if self.target_ms is None else self.stats.median < self.target_ms

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "stats": self.stats.to_dict(), "baseline": self.baseline, "ratio": self.ratio,
                "target_ms": self.target_ms, "meets_target": self.meets_target, "note": self.note}
