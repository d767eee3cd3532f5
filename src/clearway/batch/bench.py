"""Throughput of batch runs: serial loop vs Ray with 1, 2, ... workers, on the same inputs in one run.

Ray is started once before the timed runs (its start-up is measured on its own), so each row is the time
to build the workers (models loaded) and process every input. Rows are medians over ``repeat`` runs with
their spread; ``ratio`` is the row's wall time over the serial loop's, measured in the same call.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import require
from ..serialise import markdown_table
from ..timing import Stats
from .inputs import BatchInput
from .scheduler import BatchOptions, WorkerSpec, run_batch


@dataclass
class BatchBenchRow:
    """One configuration: wall time per batch (ms stats), frames per batch, throughput, ratio to serial."""

    name: str
    workers: int
    wall: Stats
    frames: int
    fps: float
    ratio: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "workers": self.workers, "wall_ms": self.wall.to_dict(), "frames": self.frames,
                "fps": round(self.fps, 2), "ratio": None if self.ratio is None else round(self.ratio, 3)}


def bench_batch(items: list[BatchInput], config: Any, *, workers: tuple[int, ...] = (1, 2), repeat: int = 3,
                max_frames: int | None = None, cpus_per_worker: float = 1.0) -> tuple[list[BatchBenchRow], float]:
    """Time the serial loop and Ray with each worker count; returns the rows and Ray's start-up in s."""
    ray = require("ray", "ray", "batch benchmark on Ray")
    spec = WorkerSpec("run", config, {"video": False, "jsonl": True, "max_frames": max_frames})
    configs = [("serial loop", 1, BatchOptions(serial=True, progress=False))]
    configs += [(f"ray, {w} worker{'s' if w > 1 else ''}", w,
                 BatchOptions(workers=w, cpus_per_worker=cpus_per_worker, progress=False)) for w in workers]
    t0 = time.monotonic()
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=max(max(workers) * cpus_per_worker, 1), include_dashboard=False, log_to_driver=False,
                 logging_level=logging.ERROR, object_store_memory=256 * 2**20)
    ray_start_s = time.monotonic() - t0
    rows: list[BatchBenchRow] = []
    scratch = Path(tempfile.mkdtemp(prefix="clearway-batch-bench-"))
    try:
        for name, w, options in configs:
            walls, frames = [], 0
            for k in range(repeat):
                out = scratch / f"{w}-{name[:3]}-{k}"
                t = time.monotonic()
                outcomes = run_batch(items, out, spec, options)
                walls.append((time.monotonic() - t) * 1e3)
                frames = sum(int(o.summary.get("frames", 0)) for o in outcomes)
                shutil.rmtree(out, ignore_errors=True)
            stats = Stats.of(walls)
            rows.append(BatchBenchRow(name, w, stats, frames, frames / (stats.median / 1e3)))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
        if started:
            ray.shutdown()
    base = rows[0].wall.median
    for r in rows:
        r.ratio = r.wall.median / base
    return rows, ray_start_s


def to_markdown(rows: list[BatchBenchRow], ray_start_s: float, inputs: int) -> str:
    """The rows as a Markdown table (wall time per batch of ``inputs`` inputs)."""
    table = markdown_table(
        ["configuration", "wall per batch, median (min-max)", "frames", "throughput", "wall vs serial"],
        [[r.name, f"{r.wall.median / 1e3:.1f} s ({r.wall.min / 1e3:.1f}-{r.wall.max / 1e3:.1f}, n={r.wall.n})",
          r.frames, f"{r.fps:.1f} frames/s", f"{r.ratio:.2f}x"] for r in rows])
    return f"{inputs} inputs per batch; local Ray start-up {ray_start_s:.1f} s (not in the rows).\n\n{table}"
