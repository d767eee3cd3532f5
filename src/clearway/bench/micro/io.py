"""Micro-benchmark: what reading and writing add to the per-frame time (target: under 10 %).

On the shared walk video (854x480, resized to 640 wide) this measures, per frame:

* ``io.read``: decode + bicubic resize (:func:`open_source`);
* ``io.write``: annotate + MP4 write + JSONL line (the outputs stage);
* ``io.read+write``: both, against ``io.process_ref`` = one YOLOv8n int8 ONNX inference at
  640x640 (the desktop preset's detector), measured in the same run. ``ratio`` is
  ``process_ref / (read+write)``: above 10 means the overhead is under 10 %.

And the same question end to end: ``io.run.pipeline`` is the per-frame time of the ``desktop``
preset's pipeline on frames decoded beforehand, ``io.run.with_io`` the per-frame time of the full
run loop (``clearway.io.run``: the prefetching file source, the pipeline, MP4 + JSONL outputs) on
the same video; the difference is what reading and writing really add once decoding runs on its
own thread (target: under 10 % of ``io.run.pipeline``).

Run: ``python -c "from clearway.bench.micro import io as b; [print(r) for r in b.run()]"``.
"""

from __future__ import annotations

import itertools
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ...timing import BenchRow, Stats, measure

VIDEO = ("data", "video", "shakib75bd_test_video2.mp4")
MODEL = ("models", "yolov8n_int8.onnx")


def _fixtures() -> Path:
    default = Path(__file__).resolve().parents[4].parent / "shared"
    return Path(os.environ.get("CLEARWAY_FIXTURES", default))


class _Cycle:
    """Endless frames from a file (reopened at the end)."""

    def __init__(self, path: Path, cfg: Any):
        self.path, self.cfg = path, cfg
        self._open()

    def _open(self) -> None:
        from ...io.sources import open_source

        self.src = open_source(self.path, self.cfg)
        self.it = self.src.frames()

    def __call__(self) -> Any:
        try:
            return next(self.it)
        except StopIteration:
            self.src.close()
            self._open()
            return next(self.it)

    def close(self) -> None:
        self.src.close()


def _reference(model: Path) -> Any:
    """One YOLOv8n inference on a letterboxed 640x640 input (pre-processing included)."""
    import cv2
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 2
    session = ort.InferenceSession(str(model), opts, providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name

    def infer(image: np.ndarray) -> Any:
        h, w = image.shape[:2]
        s = 640 / max(h, w)
        canvas = np.full((640, 640, 3), 114, np.uint8)
        nh, nw = round(h * s), round(w * s)
        canvas[:nh, :nw] = cv2.resize(image, (nw, nh))
        blob = canvas[:, :, ::-1].transpose(2, 0, 1)[None].astype(np.float32) / 255.0
        return session.run(None, {name: blob})

    return infer


def _result(frame: Any) -> Any:
    from ...types import Action, Decision, Detections, FrameResult, ObstacleGrid

    occ = np.zeros((6, 8), bool)
    occ[3:, 2:5] = True
    dets = Detections([[100, 80, 220, 300], [400, 120, 470, 260], [30, 40, 90, 200]], [0.9, 0.7, 0.4], [0, 1, 0],
                      {0: "person", 1: "bicycle"}, distance_m=[3.1, 6.4, np.nan])
    return FrameResult(frame=frame, detections=dets, grid=ObstacleGrid(occ), grid_raw=ObstacleGrid(occ),
                       decision=Decision(Action.STOP, "Stop. Person ahead."), timings={"detector": 60.0})


def _run_loop_rows(video: Path, n: int) -> list[BenchRow]:
    """``io.run.pipeline`` (pre-decoded frames) vs ``io.run.with_io`` (the real run loop), per frame."""
    import time

    from ...config import load_config, with_overrides
    from ...errors import ClearwayError
    from ...io.runner import run as run_loop
    from ...io.sources import open_source
    from ...pipeline import Pipeline

    os.environ.setdefault("CLEARWAY_MODEL_PATH", str(_fixtures() / "models"))
    try:
        cfg = load_config(preset="desktop", overrides={"pipeline": {"stale_after_s": 30.0}})
        pipe = Pipeline.from_config(cfg)
    except ClearwayError as exc:
        return [BenchRow("io.run.with_io", Stats.of([]), note=f"skipped: {exc}")]
    src = open_source(video, cfg.source.model_copy(update={"prefetch": 0}))
    frames = [f for _, f in zip(range(n + 5), src.frames())]
    src.close()
    plain = []
    with pipe:
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            pipe.process(f)
            if i >= 5:
                plain.append((time.perf_counter() - t0) * 1e3)
    with tempfile.TemporaryDirectory() as tmp:
        out_cfg = with_overrides(cfg, {"output": {"video": f"{tmp}/run.mp4", "jsonl": f"{tmp}/run.jsonl"}})
        stamps: list[float] = []
        run_loop(video, out_cfg, max_frames=n + 5, on_result=lambda r: stamps.append(time.perf_counter()))
    loop = [(b - a) * 1e3 for a, b in itertools.pairwise(stamps[5:])]
    a, b = Stats.of(plain), Stats.of(loop)
    added = 100 * (b.median - a.median) / a.median
    return [
        BenchRow("io.run.pipeline", a, note="desktop preset on pre-decoded frames (no source, no outputs)"),
        BenchRow("io.run.with_io", b, baseline="io.run.pipeline", ratio=a.median / b.median,
                 target_ms=1.1 * a.median,
                 note=f"full run loop with prefetching reader + MP4 + JSONL: {added:+.1f}% per frame (target < 10%)"),
    ]


def run(quick: bool = False) -> list[BenchRow]:
    """Rows ``io.read``, ``io.write``, ``io.process_ref`` and ``io.read+write`` (vs ``io.process_ref``)."""
    from ...config import SourceConfig
    from ...io.outputs import JsonlSink, OutputsStage, VideoSink

    video, model = _fixtures().joinpath(*VIDEO), _fixtures().joinpath(*MODEL)
    if not video.exists() or not model.exists():
        nan = Stats.of([])
        return [BenchRow("io.read+write", nan, note=f"skipped: {video} or {model} not found")]
    runs, ref_runs = (60, 10) if quick else (300, 40)
    frames = _Cycle(video, SourceConfig(target_width=640))
    infer = _reference(model)
    with tempfile.TemporaryDirectory() as tmp:
        stage = OutputsStage(video=VideoSink(Path(tmp) / "bench.mp4", fps=30), jsonl=JsonlSink(Path(tmp) / "b.jsonl"))
        sample = _result(frames())
        try:
            read = measure(frames, runs=runs, warmup=10)
            write = measure(lambda: stage(_result(sample.frame)), runs=runs, warmup=10)
            both = measure(lambda: stage(_result(frames())), runs=runs, warmup=10)
            ref = measure(lambda: infer(sample.frame.image), runs=ref_runs, warmup=3)
        finally:
            stage.close()
            frames.close()
    target = 0.1 * ref.median
    pct = 100 * both.median / ref.median
    return [*_run_loop_rows(video, 20 if quick else 80),
        BenchRow("io.read", read, note="decode 854x480 H.264 + bicubic resize to 640x360"),
        BenchRow("io.write", write, note="annotate + mp4v write + JSONL line, 640x360"),
        BenchRow("io.process_ref", ref, note="YOLOv8n int8 ONNX, 640x640, onnxruntime 2 threads"),
        BenchRow("io.read+write", both, baseline="io.process_ref", ratio=ref.median / both.median, target_ms=target,
                 note=f"reader + writer = {pct:.1f}% of per-frame processing (target < 10%)"),
    ]


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print(row.name, f"{row.stats.median:.2f} ms", row.note)
