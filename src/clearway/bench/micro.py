"""Collect the concept micro-benchmarks (``clearway.<pkg>.benchmarks.run(quick)``).

Each concept with a speed target provides ``run(quick: bool = False) -> list[BenchRow]``; a
module that does not exist (yet) is skipped and reported as such.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..timing import BenchRow

MODULES = (
    "clearway.detect.benchmarks",
    "clearway.grid.benchmarks",
    "clearway.depth.benchmarks",
    "clearway.stereo.benchmarks",
    "clearway.reasoning.benchmarks",
    "clearway.geometry.benchmarks",
    "clearway.io.benchmarks",
)


@dataclass
class MicroResult:
    rows: list[tuple[str, BenchRow]] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def collect(quick: bool = False, modules: Sequence[str] = MODULES) -> MicroResult:
    """Run every available micro-benchmark module in order; missing modules are skipped.

    Only a missing *module itself* is skipped; an ImportError inside an existing module propagates.
    """
    out = MicroResult()
    for name in modules:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):
                out.skipped.append(name)
                continue
            raise
        for row in mod.run(quick=quick):
            out.rows.append((name.split(".")[1] if name.startswith("clearway.") else name, row))
    return out


def _f(x: float | None, nd: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{nd}f}"


HEADER = ["module", "benchmark", "median ms", "p95 ms", "n", "baseline", "ratio", "target ms", "meets", "note"]


def rows(result: MicroResult) -> list[list[str]]:
    out = []
    for module, r in result.rows:
        meets = {True: "yes", False: "NO", None: "-"}[r.meets_target]
        out.append([module, r.name, _f(r.stats.median), _f(r.stats.p95), str(r.stats.n), r.baseline or "-",
                    _f(r.ratio, 2), _f(r.target_ms, 3), meets, r.note])
    return out
