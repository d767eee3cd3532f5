"""Micro-benchmarks of the geometry step (``clearway bench --micro``).

Target: the geometry step for 20 objects, ground contact + size prior + combination +
position + corridor + scale-change TTC (the stage with a fixed horizon), <= 0.2 ms median. The
baseline is the same per-object maths in a plain Python loop (``math``), measured in the same call;
the horizon cues (vanishing lines on a 640x360 frame, objects) are reported alongside (no target).
"""

from __future__ import annotations

import math

import numpy as np

from ...timing import BenchRow, measure

TARGET_MS = 0.2


def _scene(n: int = 20, width: int = 640, height: int = 360, seed: int = 0):
    rng = np.random.default_rng(seed)
    x1 = rng.uniform(0, width - 80, n)
    y2 = rng.uniform(height * 0.55, height - 2, n)
    bh = rng.uniform(15, 120, n)
    xyxy = np.stack([x1, y2 - bh, x1 + rng.uniform(10, 80, n), y2], axis=1)
    return xyxy.astype(np.float32)


def reference(cam, xyxy, names, priors, row_sigma, horizon_sigma, height_sigma, half_width):
    """Per-object Python reference: ground contact, size prior, inverse-variance mean, X, in path."""
    out = []
    s, c = math.sin(cam.pitch_rad), math.cos(cam.pitch_rad)
    for (x1, y1, x2, y2), name in zip(xyxy.tolist(), names):
        b = (y2 - cam.cy) / cam.fy
        down, fwd = b * c + s, c - b * s
        ests = []
        if down > 1e-6:
            zg = cam.height_m * fwd / down
            dz = cam.height_m / (cam.fy * down * down)
            ests.append((zg, math.sqrt(dz * dz * (row_sigma ** 2 + horizon_sigma ** 2)
                                       + (zg * height_sigma / cam.height_m) ** 2)))
        if name in priors and y2 - y1 > 0.5:
            ho, so = priors[name]
            zs = cam.fy * ho / (y2 - y1)
            ests.append((zs, zs * math.hypot(so / ho, math.sqrt(2) * row_sigma / (y2 - y1))))
        if not ests:
            out.append((math.nan, math.nan, -1))
            continue
        w = sum(1 / e[1] ** 2 for e in ests)
        z = sum(e[0] / e[1] ** 2 for e in ests) / w
        xl = z * (x1 - cam.cx) / cam.fx / fwd
        xr = z * (x2 - cam.cx) / cam.fx / fwd
        out.append((z, 1 / math.sqrt(w), int(xr >= -half_width and xl <= half_width)))
    return out


def run(quick: bool = False) -> list[BenchRow]:
    from ...config import load_config
    from ...geometry.horizon import horizon_from_lines, horizon_from_objects
    from ...geometry.priors import HEIGHT_PRIORS
    from ...geometry.stage import GeometryStage
    from ...types import Detections, Frame, FrameResult

    runs, warmup = (300, 30) if quick else (3000, 300)
    cfg = load_config(overrides=["camera.enabled=true", "camera.hfov_deg=70", "camera.height_m=1.5",
                                 "source.target_width=640"])
    stage = GeometryStage(cfg)
    cam = stage.camera(640, 360)
    xyxy = _scene()
    names_map = {0: "person", 1: "car", 2: "bicycle", 3: "chair"}
    cls = np.arange(20) % 4
    frame = Frame(np.zeros((360, 640, 3), np.uint8))
    t = [0.0]

    dets = Detections(xyxy, np.ones(20), cls, names_map, track_id=np.arange(20))
    result = FrameResult(frame, detections=dets)

    def step():  # the detector's output is given; the stage (re)writes its geometry fields every call
        t[0] += 0.033
        frame.timestamp = t[0]
        result.timings.clear()
        stage(result)
        return result

    names = [names_map[int(c)] for c in cls]
    k = 640 / 640

    def slow():
        return reference(cam, xyxy, names, HEIGHT_PRIORS, 1.5 * k, 4.0 * k, 0.05, 0.5)

    base = measure(slow, runs=max(100, runs // 4), warmup=20)
    st = measure(step, runs=runs, warmup=warmup)
    rows = [BenchRow("geometry.step 20 objects (stage, fixed horizon)", st, baseline="per-object Python reference",
                     ratio=base.median / st.median, target_ms=TARGET_MS,
                     note=f"reference median {base.median * 1e3:.1f} us (no TTC, no footprint limits, no Detections)")]
    from ...geometry.position import object_geometry

    rows.append(BenchRow("geometry.object_geometry 20 objects",
                         measure(lambda: object_geometry(cam, xyxy, names), runs=runs, warmup=warmup)))
    rng = np.random.default_rng(3)
    img = (rng.random((360, 640)) * 40).astype(np.uint8)
    import cv2

    for x_bottom in (100, 540, 200, 440):  # four lane-like edges meeting at (320, 200)
        cv2.line(img, (x_bottom, 359), (320, 200), 255, 3)
    rows.append(BenchRow("geometry.horizon_from_lines 640x360",
                         measure(lambda: horizon_from_lines(img), runs=max(20, runs // 20), warmup=5)))
    rows.append(BenchRow("geometry.horizon_from_objects 20 objects",
                         measure(lambda: horizon_from_objects(xyxy, names, 1.5, 360), runs=runs, warmup=warmup)))
    return rows
