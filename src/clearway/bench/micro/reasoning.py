"""Micro-benchmarks of the reasoning step (``clearway bench --micro``).

Target: the reasoning step - zones, tiers and the decision for 20 objects,
ground check excluded - under 0.2 ms median per frame. The baseline row is the same
step for an empty frame, measured in the same call; the ground checks on a 640x480
nearness map are reported alongside (no target), and so is the appearance-based floor check
(:mod:`clearway.reasoning.floor`) on a QVGA (320x180, the mcu preset's frame) textured image, against the reasoning
step of the same call.
"""

from __future__ import annotations

import numpy as np

from ...config import ReasoningConfig
from ...reasoning.engine import decide
from ...reasoning.hazard import ground_plane_check, seed_ground_check
from ...reasoning.stage import floor_of
from ...reasoning.zones import classify
from ...timing import BenchRow, measure
from ...types import Decision, DepthMap, Detections, HazardWarning

TARGET_MS = 0.2


def scene(n: int = 20, width: int = 640, height: int = 480, seed: int = 0):
    """A reproducible frame: ``n`` random boxes, a smooth nearness map, proposals and a warning."""
    rng = np.random.default_rng(seed)
    x1 = rng.uniform(0, width - 60, n)
    y1 = rng.uniform(0, height - 120, n)
    xyxy = np.stack([x1, y1, x1 + rng.uniform(20, 60, n), y1 + rng.uniform(40, 120, n)], axis=1)
    dets = Detections(xyxy, rng.uniform(0.3, 1.0, n), rng.integers(0, 4, n),
                      {0: "person", 1: "bicycle", 2: "car", 3: "chair"})
    rows = np.linspace(0, 1, height, dtype=np.float32)[:, None]
    nearness = np.clip(rows * np.ones((1, width), np.float32) + rng.normal(0, 0.02, (height, width)), 0, 1)
    proposals = {"grid_direction": Decision("forward", "")}
    warnings = [HazardWarning("collision", "safe")]
    return dets, DepthMap(nearness.astype(np.float32)), proposals, warnings


def run(quick: bool = False) -> list[BenchRow]:
    runs, warmup = (200, 20) if quick else (2000, 200)
    cfg = ReasoningConfig()
    dets, depth, proposals, warnings = scene(20)
    empty = Detections.empty(dets.names)

    def step(d=dets):
        objects = classify(d, depth, 640, cfg)
        return decide(objects, proposals=proposals, warnings=warnings, config=cfg)

    base = measure(lambda: step(empty), runs=runs, warmup=warmup)
    full = measure(step, runs=runs, warmup=warmup)
    rows = [
        BenchRow("reasoning.step empty frame", base, note="baseline: classify + decide, 0 objects"),
        BenchRow("reasoning.step 20 objects", full, baseline="reasoning.step empty frame",
                 ratio=base.median / full.median, target_ms=TARGET_MS,
                 note="classify (centre sampling) + decide, ground check excluded"),
    ]
    seed_stats = measure(lambda: seed_ground_check(depth.nearness, cfg.hazard_threshold, cfg.hazard_stride),
                         runs=runs // 4, warmup=warmup // 4)
    rows.append(BenchRow("reasoning.ground seed 640x480", seed_stats, note="seed 002 §3.4 strip medians"))
    plane = measure(lambda: ground_plane_check(depth.nearness, cfg.plane_threshold, cfg.hazard_stride),
                    runs=runs // 4, warmup=warmup // 4)
    rows.append(BenchRow("reasoning.ground plane 640x480", plane, baseline="reasoning.ground seed 640x480",
                         ratio=seed_stats.median / plane.median, note="ground-plane consistency variant"))
    rng = np.random.default_rng(1)
    img = cv2_blur(rng.integers(0, 256, (180, 320, 3), dtype=np.uint8))
    floor = measure(lambda: floor_of(img, cfg), runs=runs // 4, warmup=warmup // 4)
    rows.append(BenchRow("reasoning.floor 320x180", floor, baseline="reasoning.step 20 objects",
                         ratio=full.median / floor.median, note="appearance-based floor check, 3 zones (mcu preset)"))
    return rows


def cv2_blur(img: np.ndarray) -> np.ndarray:
    """A smoothed noise image: texture at several scales, like a camera frame's."""
    import cv2

    return cv2.GaussianBlur(img, (0, 0), 1.5)
