"""``clearway eval ttc synthetic``: time to collision and the forward-collision warning on rendered approaches.

Each scenario is a clip of :mod:`clearway.synthetic` (exact ground truth) with one object; the boxes are
the renderer's ground-truth boxes (tracked by object id, so the detector is not what is measured). The
geometry stage gives each box its scale-change TTC and in-path flag, the collision stage (``speed_mps``
0, so only the TTC rules act: WARNING below ``collision.ttc_warning_s`` = 2.5 s, with its hysteresis,
hold frames and cooldown) the warning. Ground-truth TTC = nearest visible distance / closing speed.

Scenarios: ``approach_parked`` (driving at 8 m/s towards a parked car), ``approach_walker`` (a person
walking towards a slowly moving camera), ``receding`` (a car pulling away), ``parallel`` (a car at a
constant distance ahead), ``adjacent_lane`` (a parked car in the next lane being passed: it grows, but
is out of the corridor), ``crossing_far`` (a person crossing 15 m ahead: no approach).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..serialise import markdown_table, number_cell
from .runners import EvalResult, _progress

TTC_TOLERANCE = 0.15
TTC_SCORED_BELOW_S = 4.0


@dataclass(frozen=True)
class TTCScenario:
    name: str
    speed_mps: float  # camera forward speed
    obstacle: Any
    object_vz: float  # object forward velocity (world), m/s
    expect_warning: bool
    duration_s: float = 3.0


def scenarios() -> list[TTCScenario]:
    from ..synthetic.scene import Box, Person

    return [
        TTCScenario("approach_parked", 8.0, Box(center=(0.0, 30.0), size=(1.8, 4.0, 1.5), class_name="car"), 0.0,
                    True),
        TTCScenario("approach_walker", 1.0, Person(center=(0.2, 11.0), velocity=(0.0, -1.5)), -1.5, True),
        TTCScenario("receding", 5.0, Box(center=(0.0, 12.0), size=(1.8, 4.0, 1.5), velocity=(0.0, 8.0),
                                          class_name="car"), 8.0, False),
        TTCScenario("parallel", 5.0, Box(center=(0.0, 14.0), size=(1.8, 4.0, 1.5), velocity=(0.0, 5.0),
                                          class_name="car"), 5.0, False),
        TTCScenario("adjacent_lane", 8.0, Box(center=(3.6, 30.0), size=(1.8, 4.0, 1.5), class_name="car"), 0.0,
                    False),
        TTCScenario("crossing_far", 0.0, Person(center=(-3.0, 15.0), velocity=(1.5, 0.0)), 0.0, False),
    ]


def run_scenario(sc: TTCScenario, width: int = 320, height: int = 180, fps: float = 10.0) -> dict[str, Any]:
    """Render one scenario and run the geometry + collision stages on its ground-truth boxes."""
    from ..config import load_config
    from ..geometry.stage import GeometryStage
    from ..stereo.stage import CollisionStage
    from ..synthetic.generator import generate_scene
    from ..synthetic.scene import SceneSpec, StereoCameraSpec
    from ..types import Detections, Frame, FrameResult

    cam = StereoCameraSpec(width=width, height=height, hfov_deg=70.0, height_m=1.4, fps=fps, speed_mps=sc.speed_mps)
    scene = generate_scene(SceneSpec(name=sc.name, duration_s=sc.duration_s, camera=cam, obstacles=(sc.obstacle,)))
    cfg = load_config(overrides={
        "camera": {"enabled": True, "focal_px": cam.f, "image_size": [width, height], "height_m": cam.height_m},
        "geometry": {"corridor": "vehicle" if sc.speed_mps >= 3 else "walker"},
        "collision": {"enabled": True, "speed_mps": 0.0}})
    geo, col = GeometryStage(cfg), CollisionStage(cfg)
    closing = sc.speed_mps - sc.object_vz
    frames = []
    for f in scene.frames:
        boxes = [b for b in f.boxes if not b.truncated]
        t = f.index / fps
        names = {0: "car", 1: "person"}
        dets = Detections([b.xyxy for b in boxes], np.ones(len(boxes)),
                          [1 if b.class_name == "person" else 0 for b in boxes], names,
                          track_id=[b.object_id for b in boxes])
        r = FrameResult(Frame(f.image, index=f.index, timestamp=t), detections=dets)
        geo(r)
        col(r)
        for k, b in enumerate(boxes):
            gt = b.nearest_m / closing if closing > 0 else math.inf
            est = float(dets.data["ttc_s"][k])
            frames.append({"t": round(t, 3), "gt_ttc_s": gt, "ttc_s": est if math.isfinite(est) else None,
                           "in_path": int(dets.data["in_path"][k]), "level": r.warnings[k].level.value,
                           "nearest_m": b.nearest_m})
    scored = [fr for fr in frames if math.isfinite(fr["gt_ttc_s"]) and fr["gt_ttc_s"] < TTC_SCORED_BELOW_S
              and fr["ttc_s"] is not None]
    rel = [abs(fr["ttc_s"] - fr["gt_ttc_s"]) / fr["gt_ttc_s"] for fr in scored]
    warned = any(fr["level"] == "warning" for fr in frames)
    first = next((fr for fr in frames if fr["level"] == "warning"), None)
    return {"scenario": sc.name, "expect_warning": sc.expect_warning, "warned": warned,
            "correct": warned == sc.expect_warning, "frames": len(frames), "scored": len(scored),
            "median_rel": float(np.median(rel)) if rel else math.nan,
            "p90_rel": float(np.percentile(rel, 90)) if rel else math.nan,
            "within_15": float(np.mean(np.array(rel) <= TTC_TOLERANCE)) if rel else math.nan,
            "first_warning_gt_ttc_s": None if first is None else round(first["gt_ttc_s"], 3),
            "series": frames}


def eval_ttc(progress: bool = True, names: list[str] | None = None) -> EvalResult:
    rows = [run_scenario(sc) for sc in _progress([s for s in scenarios() if not names or s.name in names],
                                                   "ttc", None, progress)]
    approaches = [r for r in rows if r["expect_warning"]]
    rel = [x for r in approaches for x in [r["median_rel"]] if math.isfinite(x)]
    metrics = {"scenarios": len(rows), "correct": sum(r["correct"] for r in rows),
               "approach_median_rel": float(np.median(rel)) if rel else math.nan,
               "approach_worst_p90_rel": max((r["p90_rel"] for r in approaches), default=math.nan)}
    items = [{k: v for k, v in r.items() if k != "series"} for r in rows]
    notes = [f"TTC scored where ground truth < {TTC_SCORED_BELOW_S} s; tolerance {TTC_TOLERANCE:.0%}",
             "boxes: the renderer's exact boxes (integer pixels, 320x180, 10 fps), tracked by object id",
             "warning: the collision stage with speed_mps = 0 (TTC rule only), hysteresis/hold/cooldown as configured"]
    return EvalResult("ttc", "synthetic", metrics, items, series={r["scenario"]: r["series"] for r in rows},
                      notes=notes)


def section(result: EvalResult) -> str:
    f = number_cell
    m = result.metrics
    lines = ["## ttc: synthetic approaches", "",
             f"{m['correct']} of {m['scenarios']} scenarios warn exactly when they should.", "",
             markdown_table(["scenario", "expect warning", "warned", "frames scored", "median rel. error",
                             "p90 rel. error", "within 15 %", "GT TTC at first warning (s)"],
                            [[r["scenario"], r["expect_warning"], r["warned"], r["scored"], f(r["median_rel"], True),
                              f(r["p90_rel"], True), f(r["within_15"], True), f(r["first_warning_gt_ttc_s"])]
                             for r in result.items])]
    lines += ["", *[f"- {n}" for n in result.notes]]
    return "\n".join(lines) + "\n"
