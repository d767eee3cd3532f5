"""Micro-benchmarks of the stereo concept (``clearway bench --micro``).

The SGBM reference rows first, at 640x360 with 64 disparities on a synthetic textured pair, measured
interleaved (baseline and candidate alternate in one loop, so the shared machine's load hits both):
the plain OpenCV SGBM reference (:func:`clearway.stereo.disparity.plain_sgbm`) against the default
matcher (left margin + coarse left-right check), the full-scale left-right check and WLS; the learned
backends' cost per frame (HITNet, AnyNet) when their models are found. Then the seed 004 rows:
SGBM at 640x360 with 64 disparities (seed 004 parameters), its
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

from ...config import StereoConfig, load_config
from ...timing import BenchRow, Stats, measure
from ...types import Detections, Frame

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


def interleaved(fns: dict[str, object], runs: int, warmup: int) -> dict[str, Stats]:
    """Time several callables alternately (``runs`` rounds after ``warmup``), one :class:`Stats` each."""
    import time

    for _ in range(warmup):
        for fn in fns.values():
            fn()
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            samples[k].append((time.perf_counter() - t0) * 1e3)
    return {k: Stats.of(v) for k, v in samples.items()}


def sgbm_reference_rows(left: np.ndarray, right: np.ndarray, runs: int, warmup: int) -> list[BenchRow]:
    """Plain SGBM vs the default filters (and variants), and the learned backends, at 640x360 / 64."""
    from ...errors import ClearwayError
    from ...stereo.disparity import StereoMatcher, plain_sgbm
    from ...stereo.learned import LearnedMatcher

    cfg = StereoConfig(num_disparities=ND)
    fns = {"plain": lambda: plain_sgbm(left, right, ND)}
    for label, c in (("default", cfg), ("lr_full_scale", cfg.model_copy(update={"lr_scale": 1.0})),
                     ("no_lr_check", cfg.model_copy(update={"lr_check": False})),
                     ("wls", cfg.model_copy(update={"wls": True}))):
        m = StereoMatcher(F_PX, B_M, config=c)
        fns[label] = lambda m=m: m.compute(left, right, allow_empty=True)
    notes = {"default": "3way grey, left margin, LR check at 0.5 scale, uniqueness 15",
             "lr_full_scale": "LR check with a full-scale right pass", "no_lr_check": "left margin only",
             "wls": "WLS with its confidence map (cv2.ximgproc)"}
    learned_notes = {}
    for method in ("hitnet", "anynet"):
        try:
            lm = LearnedMatcher(F_PX, B_M, config=StereoConfig(method=method))
        except ClearwayError as exc:
            learned_notes[method] = f"skipped: {exc}"
            continue
        fns[method] = lambda lm=lm: lm.compute(left, right, allow_empty=True)
        notes[method] = f"{method} through ONNX Runtime, photometric validity, {lm.nets[0].path.name}"
    stats = interleaved(fns, runs, warmup)
    base = f"stereo.plain_sgbm_{W}x{H}_nd{ND}"
    rows = [BenchRow(base, stats["plain"], note="plain reference: cv2.StereoSGBM 3way grey, P1 8*25, P2 32*25")]
    for k, st in stats.items():
        if k == "plain":
            continue
        cost = st.median / stats["plain"].median
        rows.append(BenchRow(f"stereo.{k}_{W}x{H}" + ("" if k in ("hitnet", "anynet") else f"_nd{ND}"), st,
                             baseline=base, ratio=stats["plain"].median / st.median,
                             note=f"{notes[k]}; cost {cost:.2f}x plain SGBM"))
    for method, note in learned_notes.items():
        rows.append(BenchRow(f"stereo.{method}_{W}x{H}", Stats.of([]), note=note))
    return rows


def run(quick: bool = False) -> list[BenchRow]:
    from ...stereo.disparity import StereoMatcher
    from ...stereo.distance import object_distances
    from ...stereo.stage import build_collision, build_disparity, build_distance

    runs, warmup = (8, 2) if quick else (40, 5)
    left, right = synthetic_pair()
    rows: list[BenchRow] = sgbm_reference_rows(left, right, max(4, runs // 2) if quick else 20, 2)

    base_cfg = StereoConfig(num_disparities=ND, mode="sgbm", grayscale=False, uniqueness_ratio=10,
                            speckle_window_size=100, speckle_range=32, lr_check=False, pad_left=False)
    m = StereoMatcher(F_PX, B_M, config=base_cfg)
    base = measure(lambda: m.compute(left, right), runs=runs, warmup=warmup)
    name = f"stereo.sgbm_{W}x{H}_nd{ND}"
    rows.append(BenchRow(name, base, note="seed 004 parameters, mode sgbm, colour input, no filters"))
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

    from ...pipeline import FunctionStage, Pipeline

    def fake_detector(result):
        result.detections = _boxes(10)

    pipe = Pipeline([FunctionStage("boxes", fake_detector), build_disparity(cfg)], [build_distance(cfg)],
                    [build_collision(cfg)], concurrent=False)
    rows += _pipeline_rows(pipe, frames, runs, "stereo.e2e", "fixed boxes, no detector")

    from ...detect.stage import build as build_detector

    try:
        det_cfg = cfg.model_copy(update={"detector": cfg.detector.model_copy(
            update={"enabled": True, "model": detector_model(), "classes": ["car", "truck", "bus", "person"],
                    "track": True})})
        det = build_detector(det_cfg)
    except Exception as exc:  # no model file or runtime here: report why the row is missing
        rows.append(BenchRow("stereo.with_detector", Stats.of([]), note=f"skipped: {type(exc).__name__}: {exc}"))
        return rows
    pipe = Pipeline([det, build_disparity(cfg)], [build_distance(cfg)], [build_collision(cfg)], concurrent=True)
    rows += _pipeline_rows(pipe, frames, runs, "stereo.with_detector", "YOLOv8n + SGBM concurrently")
    return rows
