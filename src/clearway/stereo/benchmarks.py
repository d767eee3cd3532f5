"""Micro-benchmarks of the stereo concept (``clearway bench --micro``).

SGBM at 640x360 with 64 disparities (seed 004 parameters) on a synthetic textured pair, its
variants against it (3-way mode, half-resolution matching), per-object distance for 10 boxes,
the stereo pipeline end to end (disparity -> distance + obstacle map -> collision), and, when the
detector module and a YOLOv8n model are available, the same pipeline with detection running
concurrently (per-stage medians and end-to-end FPS). No target comes from the seed for a CPU
(its 112-124 FPS are on an RTX 3080 / Jetson Orin), so rows carry no ``target_ms``.
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..config import StereoConfig, load_config
from ..timing import BenchRow, Stats, measure
from ..types import Detections, Frame

W, H, ND = 640, 360, 64
F_PX, B_M = 500.0, 0.12


def synthetic_pair(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 640x360 textured pair: a floor (disparity rising to 40 px at the bottom) and a far wall."""
    import cv2

    rng = np.random.default_rng(seed)
    left = cv2.GaussianBlur(rng.integers(0, 256, (H, W), dtype=np.uint8), (3, 3), 0.8)
    left = cv2.cvtColor(left, cv2.COLOR_GRAY2BGR)
    rows = np.arange(H, dtype=np.float32)[:, None]
    d = np.maximum(4.0, (rows - H / 2) * (40.0 / (H / 2))).repeat(W, 1).astype(np.float32)
    xs, ys = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    right = cv2.remap(left, xs + d, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return left, right


def _boxes(n: int = 10) -> Detections:
    rng = np.random.default_rng(1)
    x1 = rng.uniform(0, W - 120, n)
    y1 = rng.uniform(H / 2, H - 80, n)
    xyxy = np.stack([x1, y1, x1 + rng.uniform(40, 120, n), y1 + rng.uniform(30, 80, n)], 1)
    return Detections(xyxy, np.full(n, 0.9), np.full(n, 2), {2: "car"}, track_id=np.arange(n))


def _pipeline_rows(pipe, frames: list[Frame], runs: int, prefix: str, note: str) -> list[BenchRow]:
    samples: dict[str, list[float]] = defaultdict(list)
    for i in range(runs + 2):
        r = pipe.process(frames[i % len(frames)])
        if i < 2:
            continue  # warm-up
        for k, v in r.timings.items():
            samples[k].append(v)
    rows = []
    for key in sorted(samples):
        st = Stats.of(samples[key])
        extra = f"; {1000.0 / st.median:.1f} FPS" if key == "total" else ""
        rows.append(BenchRow(f"{prefix}.{key}", st, note=note + extra))
    return rows


def detector_model() -> str:
    """YOLOv8n int8 ONNX for the concurrent row: ``$CLEARWAY_BENCH_DETECTOR``, the shared fixture
    (``$CLEARWAY_FIXTURES/models``, default ``../shared``) or the registry name."""
    env = os.environ.get("CLEARWAY_BENCH_DETECTOR")
    if env:
        return env
    fixture = Path(os.environ.get("CLEARWAY_FIXTURES", "../shared")) / "models" / "yolov8n_int8.onnx"
    return str(fixture.resolve()) if fixture.is_file() else "clearway-yolov8n-int8-onnx"


def run(quick: bool = False) -> list[BenchRow]:
    from .disparity import StereoMatcher
    from .distance import object_distances
    from .stage import build_collision, build_disparity, build_distance

    runs, warmup = (8, 2) if quick else (40, 5)
    left, right = synthetic_pair()
    rows: list[BenchRow] = []

    base_cfg = StereoConfig(num_disparities=ND)
    m = StereoMatcher(F_PX, B_M, config=base_cfg)
    base = measure(lambda: m.compute(left, right), runs=runs, warmup=warmup)
    name = f"stereo.sgbm_{W}x{H}_nd{ND}"
    rows.append(BenchRow(name, base, note="seed 004 parameters, mode sgbm, colour input"))
    for label, cfg in (("3way", base_cfg.model_copy(update={"mode": "3way"})),
                       ("half_res", base_cfg.model_copy(update={"downscale": 0.5})),
                       ("grey", base_cfg.model_copy(update={"grayscale": True}))):
        mv = StereoMatcher(F_PX, B_M, config=cfg)
        st = measure(lambda mv=mv: mv.compute(left, right), runs=runs, warmup=warmup)
        rows.append(BenchRow(f"stereo.sgbm_{label}", st, baseline=name, ratio=base.median / st.median))

    disp = m.compute(left, right)
    dets = _boxes(10)
    st = measure(lambda: object_distances(dets, disp, 0.5, 20), runs=runs * 5, warmup=warmup)
    rows.append(BenchRow("stereo.object_distances_10", st, note="median disparity in the central half of 10 boxes"))

    cfg = load_config(overrides={"stereo": {"enabled": True, "focal_px": F_PX, "baseline_m": B_M,
                                            "num_disparities": ND},
                                 "collision": {"enabled": True, "speed_mps": 10.0}})
    frames = [Frame(left, index=i, timestamp=i / 30, right=right) for i in range(4)]

    from ..pipeline import FunctionStage, Pipeline

    def fake_detector(result):
        result.detections = _boxes(10)

    pipe = Pipeline([FunctionStage("boxes", fake_detector), build_disparity(cfg)], [build_distance(cfg)],
                    [build_collision(cfg)], concurrent=False)
    rows += _pipeline_rows(pipe, frames, runs, "stereo.e2e", "fixed boxes, no detector")

    try:
        from ..detect.stage import build as build_detector

        det_cfg = cfg.model_copy(update={"detector": cfg.detector.model_copy(
            update={"enabled": True, "model": detector_model(), "classes": ["car", "truck", "bus", "person"],
                    "track": True})})
        det = build_detector(det_cfg)
    except Exception as exc:  # the detector is another module; report why the row is missing
        rows.append(BenchRow("stereo.with_detector", Stats.of([]), note=f"skipped: {type(exc).__name__}: {exc}"))
        return rows
    pipe = Pipeline([det, build_disparity(cfg)], [build_distance(cfg)], [build_collision(cfg)], concurrent=True)
    rows += _pipeline_rows(pipe, frames, runs, "stereo.with_detector", "YOLOv8n + SGBM concurrently")
    return rows
