"""Micro-benchmarks of the depth concept (``clearway bench --micro``).

Rows (all on one 640x480 frame, medians over many runs after warm-up, same process):

* ``depth.fastdepth.1pass``: FastDepth int8 (LiteRT), one deterministic pass, pre/post included.
* ``depth.fastdepth.tta<N>``: N-pass TTA uncertainty; ``ratio`` = one pass / N passes, the note
  gives the overhead in percent (seed 003 claims 15 % for MC dropout).
* ``detector.yolov8n``, ``depth.fastdepth.1thread``: the two models alone, one thread each.
* ``depth.fusion+decision``: Alg. 3 + eq. 3.6-3.8 on frame-sized maps.
* ``pipeline.sequential`` / ``pipeline.concurrent``: detector + FastDepth + fusion + decision
  through :class:`~clearway.pipeline.Pipeline`; baseline = the sum of the two model medians,
  ``ratio > 1`` means the frame takes less than that sum.

Models come from ``clearway.models`` when present, else ``$CLEARWAY_FIXTURES/models`` (default
``../shared/models``). The detector is ``clearway.detect.load_detector``.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ...timing import BenchRow, Stats, measure

SEED_OVERHEAD = 0.15


def _model(name: str, filename: str) -> Path | None:
    from ...errors import ClearwayError
    from ...models import resolve_model

    try:
        return Path(resolve_model(name))
    except ClearwayError:  # not cached: the shared copy, if there is one
        pass
    root = Path(os.environ.get("CLEARWAY_FIXTURES", "../shared")) / "models" / filename
    return root if root.is_file() else None


def _frame() -> np.ndarray:
    import cv2

    root = Path(os.environ.get("CLEARWAY_FIXTURES", "../shared"))
    img = cv2.imread(str(root / "data" / "depth" / "kitti_object" / "image_2" / "000001.png"))
    if img is None:  # no fixture: a textured synthetic frame
        rng = np.random.default_rng(0)
        img = cv2.GaussianBlur((rng.random((480, 640, 3)) * 255).astype(np.uint8), (7, 7), 0)
    return cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA)


def _detector(threads: int) -> Any:
    path = _model("clearway-yolov8n-int8-tflite", "yolov8n_full_integer_quant.tflite")
    if path is None:
        return None
    from ...detect import load_detector

    return load_detector(path, threads=threads)


def _interleaved(tasks: dict[Any, Any], runs: int, warmup: int) -> dict[Any, Stats]:
    """Time several functions in interleaved rounds (one sample of each per round, via ``measure``),
    so that every one sees the same load on a shared, noisy machine."""
    for fn in tasks.values():
        measure(fn, runs=0, warmup=warmup)
    samples: dict[Any, list[float]] = {k: [] for k in tasks}
    for _ in range(runs):
        for k, fn in tasks.items():
            samples[k].append(measure(fn, runs=1, warmup=0).median)
    return {k: Stats.of(v) for k, v in samples.items()}


def run(quick: bool = False) -> list[BenchRow]:
    """Benchmark rows (see the module docstring)."""
    from ...config import FusionConfig
    from ...depth.estimator import load_depth_estimator
    from ...depth.stage import DepthStage, FusionStage
    from ...pipeline import FunctionStage, Pipeline
    from ...types import Frame, FrameResult

    fd = _model("clearway-fastdepth-224", "fast_depth_224.tflite")
    if fd is None:
        warnings.warn("depth benchmarks skipped: fast_depth_224.tflite not found", stacklevel=2)
        return []
    runs, warmup = (15, 3) if quick else (80, 10)
    frame = _frame()
    rows: list[BenchRow] = []

    ests = {1: load_depth_estimator(fd, threads=2)}
    for n in (2,) if quick else (2, 3, 5):
        ests[n] = load_depth_estimator(fd, threads=2, passes=n, uncertainty="tta")
    st = _interleaved({n: (lambda e=e: e.estimate(frame)) for n, e in ests.items()}, runs, warmup)
    base = st[1]
    rows.append(BenchRow("depth.fastdepth.1pass", base, note="FastDepth int8, 2 threads, 640x480, pre/post incl."))
    for n in list(ests)[1:]:
        over = st[n].median / base.median - 1
        rows.append(BenchRow(f"depth.fastdepth.tta{n}", st[n], baseline="depth.fastdepth.1pass",
                             ratio=base.median / st[n].median,
                             note=f"overhead {over:+.0%} vs one pass (seed 003 claims +{SEED_OVERHEAD:.0%})"))

    det = _detector(threads=1)
    if det is None:
        warnings.warn("pipeline benchmark skipped: yolov8n_full_integer_quant.tflite not found", stacklevel=2)
        return rows
    depth1 = load_depth_estimator(fd, threads=1)
    fcfg = FusionConfig(enabled=True)
    fusion = FusionStage(fcfg)
    probe = FrameResult(Frame(frame))
    probe.detections, probe.depth = det.detect(frame), depth1.estimate(frame)
    rows.append(BenchRow("depth.fusion+decision", measure(lambda: fusion(probe), runs=runs, warmup=warmup),
                         note=f"Alg. 3 + eq. 3.6-3.8 at 640x480, {len(probe.detections)} boxes"))

    def detect_stage(result: FrameResult) -> None:
        result.detections = det.detect(result.frame.image)

    conc: list[dict[str, float]] = []
    pipes = {c: Pipeline(perception=[FunctionStage("detector", detect_stage), DepthStage(depth1)],
                         mapping=[FusionStage(fcfg)], concurrent=c) for c in (False, True)}
    fr = Frame(frame)
    tasks = {"det": lambda: det.detect(frame), "depth": lambda: depth1.estimate(frame),
             "seq": lambda: pipes[False].process(fr), "conc": lambda: conc.append(pipes[True].process(fr).timings)}
    st = _interleaved(tasks, runs, warmup)
    for p in pipes.values():
        p.close()
    t_det, t_dep = st["det"], st["depth"]
    total = t_det.median + t_dep.median
    rows.append(BenchRow("detector.yolov8n", t_det, note=f"{type(det).__name__}, 1 thread, 640x480"))
    rows.append(BenchRow("depth.fastdepth.1thread", t_dep, note="FastDepth, 1 thread"))
    # within each concurrent frame: frame time / (detector stage + depth stage time of that frame)
    overlap = float(np.median([t["total"] / (t["detector"] + t["depth"]) for t in conc]))
    for key, name in (("seq", "pipeline.sequential"), ("conc", "pipeline.concurrent")):
        s = st[key]
        extra = f"; in-frame total = {overlap:.2f} x (detector + depth stage times)" if key == "conc" else ""
        rows.append(BenchRow(name, s, baseline="detector.yolov8n + depth.fastdepth.1thread", ratio=total / s.median,
                             note=f"detector+depth+fusion+decision; frame {'<' if s.median < total else '>='} "
                                  f"sum of model medians ({total:.1f} ms){extra}"))
    return rows


def main() -> None:  # pragma: no cover - manual use
    import sys

    for r in run(quick="--quick" in sys.argv):
        s: Stats = r.stats
        ratio = "" if r.ratio is None else f" ratio {r.ratio:.2f}"
        print(f"{r.name:28s} median {s.median:7.2f} ms  p95 {s.p95:7.2f}  n {s.n}{ratio}  {r.note}")


if __name__ == "__main__":  # pragma: no cover
    main()
