"""The concept micro-benchmarks, one module per concept (``clearway.bench.micro.<concept>``).

Each module provides ``run(quick: bool = False) -> list[BenchRow]``; :func:`collect` runs them in
order for ``clearway bench --micro``. A module that does not exist is skipped and reported as such.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from ...timing import BenchRow

MODULES = (
    "clearway.bench.micro.detect",
    "clearway.bench.micro.grid",
    "clearway.bench.micro.depth",
    "clearway.bench.micro.stereo",
    "clearway.bench.micro.reasoning",
    "clearway.bench.micro.geometry",
    "clearway.bench.micro.io",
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
            out.rows.append((name.rsplit(".", 1)[-1], row))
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
