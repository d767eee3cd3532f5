"""The demo's evaluation summary against a synthetic scene's own ground truth.

The scores come from ``clearway.metrics.grid`` (positive class = obstacle) and
``clearway.metrics.navigation`` (seed 003 eq. 4.1-4.3, **positive class = safe**: FP = predicted
safe while the GT is unsafe, so ``FSR = FP / (FP + TN)`` is the share of unsafe frames called safe,
the dangerous error, and ``FUR = FN / (FN + TP)`` the share of safe frames called unsafe), the same
definitions ``clearway eval`` uses. A decision is "safe" when its action lets the carrier go on
(:data:`clearway.metrics.navigation.SAFE_ACTIONS`: ``forward``, ``caution``, ``slight_left``,
``slight_right``); ``turn_left``, ``turn_right`` and ``stop`` say the path ahead is blocked.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..metrics import grid as grid_metrics
from ..metrics import navigation as nav_metrics

HARD_NUISANCES = frozenset({"dropout", "shake", "blur", "brightness", "distant_object"})
"""Nuisances that make a frame "hard" in the summary's split (pixel noise is on every frame)."""


def _occ(g: Any) -> np.ndarray:
    return np.asarray(getattr(g, "occupancy", g), dtype=bool)


def grid_scores(pred: Sequence[Any], gt: Sequence[Any]) -> dict[str, float]:
    """Per-cell accuracy, precision and recall (``clearway.metrics.grid.cell_scores``) and per-frame
    exact-match accuracy of grids vs GT grids (``ObstacleGrid`` or bool arrays of one shape)."""
    if len(pred) != len(gt) or not gt:
        raise ValueError(f"need equal, non-empty grid sequences, got {len(pred)} and {len(gt)}")
    p, t = [_occ(g) for g in pred], [_occ(g) for g in gt]
    c = grid_metrics.cell_scores(p, t)
    return {"cell_accuracy": c.accuracy, "frame_accuracy": float(np.mean([(a == b).all() for a, b in zip(p, t)])),
            "precision": c.precision, "recall": c.recall}


def navigation_scores(pred_safe: Sequence[bool], gt_safe: Sequence[bool]) -> dict[str, float]:
    """``clearway.metrics.navigation.navigation_scores`` as a flat dict: accuracy, fsr, fur and the counts."""
    if len(pred_safe) != len(gt_safe) or not gt_safe:
        raise ValueError(f"need equal, non-empty sequences, got {len(pred_safe)} and {len(gt_safe)}")
    s = nav_metrics.navigation_scores(pred_safe, gt_safe)
    c = s.confusion
    return {"accuracy": s.accuracy, "fsr": s.false_safe_rate, "fur": s.false_unsafe_rate,
            "tp": c.tp, "tn": c.tn, "fp": c.fp, "fn": c.fn}


action_is_safe = nav_metrics.action_is_safe
direction_of = nav_metrics.action_direction


def distance_mae(pred: Sequence[Any], gt: Sequence[Any]) -> tuple[float, int]:
    """Mean absolute error (m) of per-cell nearest distances over cells occupied with a finite distance in both.

    Returns ``(mae, n_cells)``; ``mae`` is NaN when no cell qualifies.
    """
    errs = []
    for gp, gg in zip(pred, gt):
        if gp.nearest_m is None or gg.nearest_m is None:
            continue
        m = _occ(gp) & _occ(gg) & np.isfinite(gp.nearest_m) & np.isfinite(gg.nearest_m)
        errs.append(np.abs(gp.nearest_m[m] - gg.nearest_m[m]))
    e = np.concatenate(errs) if errs else np.zeros(0)
    return (float(e.mean()) if e.size else math.nan), int(e.size)


def iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Intersection over union of two ``x1, y1, x2, y2`` boxes."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def box_distance_errors(pred: Sequence[Mapping[str, Any]], gt: Sequence[Any], min_iou: float = 0.5) -> list[float]:
    """|distance error| (m) of predicted boxes matched greedily (by IoU, class-agnostic) to GT boxes.

    ``pred`` are detection records (``{"xyxy": [...], "distance_m": float | None}``, as in the JSONL log);
    ``gt`` are :class:`~clearway.synthetic.GTBox`. Unknown predicted distances are skipped.
    """
    pairs = sorted(((iou(p["xyxy"], g.xyxy), i, j) for i, p in enumerate(pred) for j, g in enumerate(gt)),
                   reverse=True)
    used_p, used_g, errs = set(), set(), []
    for ov, i, j in pairs:
        if ov < min_iou:
            break
        if i in used_p or j in used_g:
            continue
        used_p.add(i)
        used_g.add(j)
        d = pred[i].get("distance_m")
        if d is not None and math.isfinite(d):
            errs.append(abs(float(d) - gt[j].distance_m))
    return errs


def summarize(scene: Any, records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The demo's evaluation summary: pipeline records (``FrameResult.to_dict()``) vs the scene's GT.

    Every number is computed from ``records``; frames without a grid count as empty grids.
    """
    from ..types import ObstacleGrid

    if len(records) != len(scene.frames):
        raise ValueError(f"{len(records)} records for {len(scene.frames)} scene frames")
    rows, cols = scene.rules.rows, scene.rules.cols
    empty = ObstacleGrid(np.zeros((rows, cols), bool))

    def grid(rec: Mapping[str, Any], key: str) -> ObstacleGrid:
        d = rec.get(key)
        return empty if d is None else ObstacleGrid.from_dict(d)

    gt_grids = [fr.grid for fr in scene.frames]
    raw = [grid(r, "grid_raw") for r in records]
    smooth = [grid(r, "grid") for r in records]
    actions = [(r.get("decision") or {}).get("action", "stop") for r in records]
    gt_nav = [fr.navigation for fr in scene.frames]
    nav = navigation_scores([action_is_safe(a) for a in actions], [n.safe for n in gt_nav])
    direction_acc = nav_metrics.direction_accuracy([direction_of(a) for a in actions], [n.direction for n in gt_nav])
    mae_raw, n_raw = distance_mae(raw, gt_grids)
    mae_smooth, n_smooth = distance_mae(smooth, gt_grids)
    box_errs: list[float] = []
    for rec, fr in zip(records, scene.frames):
        if rec.get("detections"):
            box_errs.extend(box_distance_errors(rec["detections"], fr.boxes))
    # seed 000 Fig. 4: where smoothing should help (frames hit by a nuisance) and what it costs elsewhere (lag)
    hit = [bool(set(fr.nuisances) & HARD_NUISANCES) for fr in scene.frames]
    split = {}
    for name, sel in (("nuisance_frames", hit), ("other_frames", [not h for h in hit])):
        idx = [i for i, s in enumerate(sel) if s]
        if idx:
            split[name] = {"frames": len(idx),
                           "raw": grid_scores([raw[i] for i in idx], [gt_grids[i] for i in idx])["cell_accuracy"],
                           "smoothed": grid_scores([smooth[i] for i in idx],
                                                   [gt_grids[i] for i in idx])["cell_accuracy"]}
    # seed 000 Fig. 4's measure: predicted "obstacle visible" = any occupied cell, vs GT visibility
    vis = [fr.navigation.obstacle_visible for fr in scene.frames]
    visibility = {name: grid_metrics.frame_scores([_occ(g) for g in grids], vis).accuracy
                  for name, grids in (("raw", raw), ("smoothed", smooth))}
    totals = [float(r.get("timings_ms", {}).get("total", math.nan)) for r in records]
    warnings = [w for r in records for w in r.get("warnings", [])]
    return {
        "frames": len(records),
        "grid_raw": grid_scores(raw, gt_grids),
        "grid_smoothed": grid_scores(smooth, gt_grids),
        "grid_cell_accuracy_split": split,
        "visibility_accuracy": visibility,
        "navigation": {**nav, "direction_accuracy": direction_acc},
        "distance_mae_m": {"grid_raw": mae_raw, "grid_raw_cells": n_raw, "grid_smoothed": mae_smooth,
                           "grid_smoothed_cells": n_smooth,
                           "detections": float(np.mean(box_errs)) if box_errs else math.nan,
                           "detections_matched": len(box_errs)},
        "collision_warnings": {lvl: sum(1 for w in warnings if w.get("kind") == "collision" and w.get("level") == lvl)
                               for lvl in ("caution", "warning")},
        "actions": {a: actions.count(a) for a in sorted(set(actions))},
        "errors": sum(len(r.get("errors", [])) for r in records),
        "median_frame_ms": float(np.median([t for t in totals if math.isfinite(t)])) if any(
            math.isfinite(t) for t in totals) else math.nan,
    }


def format_summary(s: Mapping[str, Any]) -> str:
    """A short Markdown table of a :func:`summarize` result."""

    def pct(x: float) -> str:
        return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f} %"

    def m(x: float) -> str:
        return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f} m"

    g0, g1, nav, dist = s["grid_raw"], s["grid_smoothed"], s["navigation"], s["distance_mae_m"]
    lines = [
        "| metric | raw grid | smoothed grid |",
        "|---|---|---|",
        f"| grid cell accuracy | {pct(g0['cell_accuracy'])} | {pct(g1['cell_accuracy'])} |",
        f"| grid frame accuracy (all cells right) | {pct(g0['frame_accuracy'])} | {pct(g1['frame_accuracy'])} |",
        f"| cell precision / recall | {pct(g0['precision'])} / {pct(g0['recall'])} "
        f"| {pct(g1['precision'])} / {pct(g1['recall'])} |",
    ]
    for name, label in (("nuisance_frames", "cell accuracy, frames with a nuisance"),
                        ("other_frames", "cell accuracy, other frames")):
        sp = s.get("grid_cell_accuracy_split", {}).get(name)
        if sp:
            lines.append(f"| {label} ({sp['frames']}) | {pct(sp['raw'])} | {pct(sp['smoothed'])} |")
    if "visibility_accuracy" in s:
        va = s["visibility_accuracy"]
        lines.append(f"| visibility accuracy (seed 000 Fig. 4) | {pct(va['raw'])} | {pct(va['smoothed'])} |")
    lines += [
        f"| nearest-distance MAE (cells) | {m(dist['grid_raw'])} ({dist['grid_raw_cells']}) "
        f"| {m(dist['grid_smoothed'])} ({dist['grid_smoothed_cells']}) |",
        "",
        "| navigation (safe = positive, seed 003 eq. 4.1-4.3) | value |",
        "|---|---|",
        f"| accuracy | {pct(nav['accuracy'])} |",
        f"| false safe rate FSR = FP/(FP+TN) | {pct(nav['fsr'])} |",
        f"| false unsafe rate FUR = FN/(FN+TP) | {pct(nav['fur'])} |",
        f"| direction accuracy | {pct(nav['direction_accuracy'])} |",
        f"| TP / TN / FP / FN | {nav['tp']} / {nav['tn']} / {nav['fp']} / {nav['fn']} |",
    ]
    if dist["detections_matched"]:
        lines.append(f"| detection distance MAE | {m(dist['detections'])} ({dist['detections_matched']} boxes) |")
    return "\n".join(lines)
