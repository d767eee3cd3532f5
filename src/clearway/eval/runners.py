"""Evaluation runners, one per kind of ground truth: grid, navigation, depth, detection, stereo,
and the synthetic scene folder.

Each runner returns an :class:`EvalResult`: JSON-ready ``metrics``, per-item rows, the series
the report plots, and notes. Models and other concepts are reached through their public APIs,
imported lazily (``clearway.detect.load_detector``, ``clearway.depth.load_depth_estimator``,
``clearway.stereo.compute_disparity``, ``clearway.synthetic.read_scene``); a runner also accepts
a ready object (detector, estimator, disparity function) so it can be driven directly.

Metric functions come from ``clearway.metrics.depth`` / ``clearway.metrics.stereo`` when those
modules define them; until then the clearly-marked private fallbacks below are used (to be
dropped once the depth and stereo helpers' modules are merged).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, NotBuiltError, require
from ..metrics import grid as grid_metrics
from ..metrics import navigation as nav_metrics
from ..types import FrameResult
from . import labels as L

KINDS = ("grid", "navigation", "depth", "detection", "stereo", "scene")


@dataclass
class EvalResult:
    """What a runner measured: ``metrics`` (JSON-ready), ``items`` (per image/frame), plot ``series``."""

    kind: str
    data: str
    metrics: dict[str, Any]
    items: list[dict[str, Any]] = field(default_factory=list)
    series: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "data": self.data, "metrics": _clean(self.metrics), "items": _clean(self.items),
                "notes": self.notes}


def _clean(x: Any) -> Any:
    """NaN -> None, numpy scalars -> Python, recursively (for JSON)."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


def _progress(it: Iterable[Any], desc: str, total: int | None = None, enabled: bool = True) -> Iterable[Any]:
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, desc=desc, total=total, unit="item", leave=False)


def _concept(module: str, attr: str) -> Any:
    """``module.attr`` of another concept, or :class:`NotBuiltError` naming it when it is absent."""
    import importlib

    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and module.startswith(exc.name):
            raise NotBuiltError(f"{module} is not built yet (needed for {attr})") from None
        raise
    fn = getattr(mod, attr, None)
    if fn is None:
        raise NotBuiltError(f"{module}.{attr} is not built yet")
    return fn


# --------------------------------------------------------------------------- predictions


def read_results_jsonl(path: str | Path) -> dict[int, FrameResult]:
    """Read ``FrameResult`` records (the JSONL that ``clearway run`` writes), keyed by frame index."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"prediction file not found: {path}")
    out: dict[int, FrameResult] = {}
    with path.open(encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                res = FrameResult.from_dict(rec)
            except json.JSONDecodeError as exc:
                raise InputError(f"{path}:{lineno}: not valid JSON ({exc.msg})") from None
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(f"{path}:{lineno}: not a clearway frame record ({exc})") from None
            out[res.frame.index] = res
    if not out:
        raise InputError(f"{path}: no frame records (the prediction file is empty)")
    return out


def run_pipeline(config: Any, frames: Iterable[Any], progress: bool = True, total: int | None = None
                 ) -> dict[int, FrameResult]:
    """Run the config's pipeline over frames; results keyed by ``frame.index``."""
    from ..pipeline import Pipeline

    out = {}
    with Pipeline.from_config(config) as pipe:
        for frame in _progress(frames, "pipeline", total, progress):
            out[frame.index] = pipe.process(frame)
    return out


def _matched(labels: Sequence[L.NavLabel], results: Mapping[int, FrameResult], source: str
             ) -> list[tuple[L.NavLabel, FrameResult]]:
    missing = [lab.frame for lab in labels if lab.frame not in results]
    if missing:
        raise InputError(f"{source}: no prediction for labelled frame(s) {missing[:10]}"
                         f"{' ...' if len(missing) > 10 else ''} ({len(missing)} of {len(labels)})")
    return [(lab, results[lab.frame]) for lab in labels]


# --------------------------------------------------------------------------- grid


def eval_grid(labels: Sequence[L.NavLabel], results: Mapping[int, FrameResult], data: str = "labels") -> EvalResult:
    """Raw vs smoothed grids against per-frame visibility and, where every label has one, GT grids."""
    pairs = _matched(labels, results, data)
    no_grid = [lab.frame for lab, r in pairs if r.grid is None or r.grid_raw is None]
    if no_grid:
        raise InputError(f"{data}: frame(s) {no_grid[:10]} have no grid/grid_raw in the predictions")
    raw = [r.grid_raw.occupancy for _, r in pairs]
    smooth = [r.grid.occupancy for _, r in pairs]
    vis = [lab.obstacle_visible for lab, _ in pairs]
    metrics: dict[str, Any] = {"frames": len(pairs),
                               "frame_raw": grid_metrics.frame_scores(raw, vis).to_dict(),
                               "frame_smoothed": grid_metrics.frame_scores(smooth, vis).to_dict()}
    notes = ["per-frame: predicted visible = any occupied cell; positive class = obstacle"]
    if all(lab.grid is not None for lab, _ in pairs):
        gt = [lab.grid for lab, _ in pairs]
        metrics["cell_raw"] = grid_metrics.cell_scores(raw, gt).to_dict()
        metrics["cell_smoothed"] = grid_metrics.cell_scores(smooth, gt).to_dict()
        metrics["cell_accuracy_smoothed"] = grid_metrics.cell_accuracy_map(smooth, gt).round(4).tolist()
    else:
        notes.append("per-cell scores need a 'grid' on every label; skipped")
    series = {"frames": [lab.frame for lab, _ in pairs], "gt": np.asarray(vis, bool),
              "raw": grid_metrics.visibility(raw), "smoothed": grid_metrics.visibility(smooth)}
    return EvalResult("grid", data, metrics, series=series, notes=notes)


# --------------------------------------------------------------------------- navigation


def eval_navigation(labels: Sequence[L.NavLabel], results: Mapping[int, FrameResult], data: str = "labels",
                    safe_actions: Iterable[Any] = nav_metrics.SAFE_ACTIONS) -> EvalResult:
    """Accuracy, false-safe and false-unsafe rates (positive class = safe), overall and per scenario,
    plus direction accuracy. A frame without a decision counts as *unsafe* (the fail-safe stop)."""
    pairs = _matched(labels, results, data)
    safe_actions = list(safe_actions)
    pred_safe, pred_dir, undecided = [], [], 0
    for _, r in pairs:
        if r.decision is None:
            undecided += 1
            pred_safe.append(False)
            pred_dir.append("stop")
        else:
            pred_safe.append(nav_metrics.action_is_safe(r.decision.action, safe_actions))
            pred_dir.append(nav_metrics.action_direction(r.decision.action))
    actual = [lab.safe for lab, _ in pairs]
    expected_dir = [lab.direction for lab, _ in pairs]
    overall = nav_metrics.navigation_scores(pred_safe, actual, pred_dir, expected_dir)
    metrics: dict[str, Any] = {"overall": overall.to_dict(), "positive_class": "safe",
                               "safe_actions": sorted(str(getattr(a, "value", a)) for a in safe_actions)}
    scenarios: dict[str, list[int]] = {}
    for i, (lab, _) in enumerate(pairs):
        scenarios.setdefault(lab.scenario or "all", []).append(i)
    if len(scenarios) > 1 or "all" not in scenarios:
        metrics["scenarios"] = {
            name: nav_metrics.navigation_scores([pred_safe[i] for i in idx], [actual[i] for i in idx],
                                                [pred_dir[i] for i in idx], [expected_dir[i] for i in idx]).to_dict()
            for name, idx in scenarios.items()}
    notes = []
    if undecided:
        notes.append(f"{undecided} frame(s) had no decision and count as unsafe")
    items = [{"frame": lab.frame, "safe": lab.safe, "predicted_safe": p, "direction": lab.direction,
              "predicted_direction": d} for (lab, _), p, d in zip(pairs, pred_safe, pred_dir)]
    return EvalResult("navigation", data, metrics, items, series={"scenarios": metrics.get("scenarios",
                      {"all": metrics["overall"]})}, notes=notes)


# --------------------------------------------------------------------------- depth


def _metric(module: str, name: str, fallback: Callable[..., float]) -> Callable[..., float]:
    """``module.name`` if that helper module defines it, else our private fallback."""
    try:
        import importlib

        fn = getattr(importlib.import_module(module), name, None)
    except ImportError:
        fn = None
    return fn if callable(fn) else fallback


# -- private fallbacks (minimal; replace by clearway.metrics.depth / .stereo after merge) --------


def _abs_rel(pred: np.ndarray, gt: np.ndarray) -> float:
    return float(np.mean(np.abs(pred - gt) / gt))


def _rmse(pred: np.ndarray, gt: np.ndarray) -> float:
    return float(np.sqrt(np.mean((pred - gt) ** 2)))


def _delta1(pred: np.ndarray, gt: np.ndarray) -> float:
    return float(np.mean(np.maximum(pred / gt, gt / pred) < 1.25))


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    stats = require("scipy.stats", "eval", "Spearman correlation")
    return float(stats.spearmanr(a, b).statistic)


def _epe(pred: np.ndarray, gt: np.ndarray) -> float:
    return float(np.mean(np.abs(pred - gt)))


def _bad_n(pred: np.ndarray, gt: np.ndarray, n: float) -> float:
    return float(np.mean(np.abs(pred - gt) > n))


# ---------------------------------------------------------------------------------------------


def _subsample(a: np.ndarray, b: np.ndarray, k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    if a.size <= k:
        return a, b
    idx = np.random.default_rng(seed).choice(a.size, k, replace=False)
    return a[idx], b[idx]


def _depth_estimator(model: Any, options: Mapping[str, Any]) -> Any:
    if model is None:
        raise InputError("depth evaluation needs --model (a depth model name or path)")
    if hasattr(model, "estimate"):
        return model
    return _concept("clearway.depth", "load_depth_estimator")(model, **options)


def eval_depth(data: str | Path, model: Any = None, limit: int | None = None, progress: bool = True,
               include_unregistered: bool = False, options: Mapping[str, Any] | None = None) -> EvalResult:
    """AbsRel, RMSE (m), delta1 and Spearman of a depth model against metric depth GT.

    AbsRel/RMSE/delta1 need metric output (``DepthMap.metric_m``); Spearman is computed between
    predicted nearness and GT inverse depth (1 = perfect depth ordering, seed 002). Pixels without
    GT are ignored; NYU raw (unregistered depth) is skipped unless ``include_unregistered``.
    """
    est = _depth_estimator(model, options or {})
    samples = L.read_depth_dataset(data)
    notes = []
    if not include_unregistered:
        skipped = [s.name for s in samples if not s.registered]
        samples = [s for s in samples if s.registered]
        if skipped:
            notes.append(f"skipped unregistered depth: {', '.join(skipped)}")
    if limit:
        samples = samples[:limit]
    if not samples:
        raise InputError(f"{data}: no usable depth samples")
    f_abs = _metric("clearway.metrics.depth", "abs_rel", _abs_rel)
    f_rmse = _metric("clearway.metrics.depth", "rmse", _rmse)
    f_d1 = _metric("clearway.metrics.depth", "delta1", _delta1)
    f_sp = _metric("clearway.metrics.depth", "spearman", _spearman)
    items, scatter_gt, scatter_pred = [], [], []
    for s in _progress(samples, "depth", len(samples), progress):
        img = L.read_image(s.image)
        dm = est.estimate(img)
        gt = s.gt()
        if dm.nearness.shape != gt.shape:
            raise InputError(f"{s.name}: depth map {dm.nearness.shape} differs from GT {gt.shape}")
        valid = np.isfinite(gt) & (gt > 0)
        row: dict[str, Any] = {"name": s.name, "gt_pixels": int(valid.sum()),
                               "spearman": f_sp(dm.nearness[valid], 1.0 / gt[valid])}
        if dm.metric_m is not None:
            mv = valid & np.isfinite(dm.metric_m) & (dm.metric_m > 0)
            p, g = dm.metric_m[mv], gt[mv]
            row.update(abs_rel=f_abs(p, g), rmse=f_rmse(p, g), delta1=f_d1(p, g))
            sg, sp = _subsample(g, p, 2000)
            scatter_gt.append(sg)
            scatter_pred.append(sp)
        items.append(row)
    keys = ("abs_rel", "rmse", "delta1", "spearman")
    metrics = {"images": len(items), "model": str(getattr(est, "name", model))}
    for k in keys:
        vals = [r[k] for r in items if r.get(k) is not None and not math.isnan(r[k])]
        metrics[k] = float(np.mean(vals)) if vals else None
    if metrics["abs_rel"] is None:
        notes.append("the model gives relative depth only: AbsRel/RMSE/delta1 need metric_m")
    notes.append("metrics are means over images; Spearman between nearness and GT inverse depth")
    series = {"gt": np.concatenate(scatter_gt) if scatter_gt else np.zeros(0),
              "pred": np.concatenate(scatter_pred) if scatter_pred else np.zeros(0)}
    return EvalResult("depth", str(data), metrics, items, series, notes)


# --------------------------------------------------------------------------- detection

KITTI_TO_COCO = {"Car": "car", "Van": "car", "Truck": "truck", "Pedestrian": "person",
                 "Person_sitting": "person", "Cyclist": "person"}
"""KITTI label_2 types scored as COCO classes (``Misc``/``Tram`` are ignored; ``DontCare`` = ignore region)."""


@dataclass
class Prediction:
    """Detections of one image for scoring: pixel ``xyxy``, scores, class names."""

    xyxy: np.ndarray
    scores: np.ndarray
    names: list[str]


def coco_detection_metrics(samples: Sequence[L.DetectionSample], predictions: Sequence[Prediction],
                           conf: float = 0.25, classes: Sequence[str] | None = None) -> dict[str, Any]:
    """mAP@0.5 and mAP@0.5:0.95 (COCO protocol, faster-coco-eval) over all predictions, and
    micro-averaged precision, recall and F1 at IoU 0.5 for predictions with score >= ``conf``.

    Only classes present in the GT are scored (``classes`` restricts further); ``ignore`` GT boxes
    (iscrowd, DontCare) are crowd regions: detections on them are neither TP nor FP.
    """
    fce = require("faster_coco_eval", "eval", "detection mAP")
    if len(samples) != len(predictions):
        raise InputError(f"{len(predictions)} predictions for {len(samples)} images")
    gt_names = sorted({n for s in samples for n, ig in zip(s.names, s.ignore) if not ig})
    names = [n for n in gt_names if classes is None or n in classes]
    if not names:
        raise InputError("no ground-truth boxes of the evaluated classes")
    cat = {n: i + 1 for i, n in enumerate(names)}

    def build(min_score: float) -> tuple[Any, Any, int]:
        images, anns, dets = [], [], []
        for i, (s, p) in enumerate(zip(samples, predictions)):
            images.append({"id": i + 1, "width": s.width, "height": s.height, "file_name": s.image.name})
            for box, n, ig in zip(s.xyxy, s.names, s.ignore):
                if n not in cat and not ig:
                    continue
                x1, y1, x2, y2 = (float(v) for v in box)
                cats = [cat[n]] if n in cat else list(cat.values())  # DontCare ignores every class
                for c in cats:
                    anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": c, "iscrowd": int(bool(ig)),
                                 "bbox": [x1, y1, x2 - x1, y2 - y1], "area": (x2 - x1) * (y2 - y1)})
            for box, sc, n in zip(p.xyxy, p.scores, p.names):
                if n in cat and sc >= min_score:
                    x1, y1, x2, y2 = (float(v) for v in box)
                    dets.append({"id": len(dets) + 1, "image_id": i + 1, "category_id": cat[n], "score": float(sc),
                                 "bbox": [x1, y1, x2 - x1, y2 - y1], "area": (x2 - x1) * (y2 - y1)})
        gt = fce.COCO()
        gt.dataset = {"images": images, "annotations": anns, "categories": [{"id": v, "name": k} for k, v in
                                                                             cat.items()]}
        gt.createIndex()
        dt = gt.loadRes(dets) if dets else None
        return gt, dt, len(dets)

    gt, dt, _ = build(0.0)
    n_gt = sum(1 for s in samples for n, ig in zip(s.names, s.ignore) if n in cat and not ig)
    out: dict[str, Any] = {"images": len(samples), "gt_boxes": n_gt, "classes": names, "conf": conf}
    if dt is None:
        out.update(map50=0.0, map50_95=0.0, precision=0.0, recall=0.0, f1=0.0, tp=0, fp=0, fn=n_gt, per_class={})
        return out
    ev = fce.COCOeval_faster(gt, dt, "bbox", print_function=lambda *a, **k: None)
    ev.run()
    stats = ev.stats_as_dict
    prec = ev.eval["precision"]  # [T, R, K, A, M]
    per_class = {}
    for k, n in enumerate(names):
        p = prec[:, :, k, 0, -1]
        p50 = p[0][p[0] > -1]
        per_class[n] = {"ap50": float(p50.mean()) if p50.size else None,
                        "ap50_95": float(p[p > -1].mean()) if (p > -1).any() else None}
    out.update(map50=float(stats["AP_50"]), map50_95=float(stats["AP_all"]), per_class=per_class)
    # P / R / F1 at the confidence threshold: COCO matching at IoU 0.5 of the kept detections
    gt2, dt2, n_kept = build(conf)
    tp = 0
    if dt2 is not None:
        ev2 = fce.COCOeval_faster(gt2, dt2, "bbox", extra_calc=True, print_function=lambda *a, **k: None)
        ev2.params.iouThrs = np.array([0.5])
        ev2.params.areaRng, ev2.params.areaRngLbl = [[0.0, 1e10]], ["all"]
        ev2.params.maxDets = [max(100, n_kept)]
        ev2.evaluate()
        ev2.accumulate()
        crowd = {a["id"] for a in gt2.anns.values() if a.get("iscrowd")}
        pairs = [tuple(int(v) for v in key.split("_", 1)) for key in ev2.eval.get("matched", {})]
        tp = len({d for d, g in pairs if g not in crowd})
        n_kept -= len({d for d, g in pairs if g in crowd} - {d for d, g in pairs if g not in crowd})
    fp, fn = n_kept - tp, n_gt - tp
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / n_gt if n_gt else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    out.update(precision=precision, recall=recall, f1=f1, tp=tp, fp=fp, fn=fn)
    return out


def _detector(model: Any, options: Mapping[str, Any]) -> Any:
    if model is None:
        raise InputError("detection evaluation needs --model (a detector name or path)")
    if hasattr(model, "detect"):
        return model
    return _concept("clearway.detect", "load_detector")(model, **options)


def eval_detection(data: str | Path, model: Any = None, conf: float = 0.25, min_conf: float = 0.001,
                   limit: int | None = None, progress: bool = True, name_map: Mapping[str, str] | None = None,
                   options: Mapping[str, Any] | None = None) -> EvalResult:
    """Run a detector over a COCO / YOLO / KITTI dataset and score it (:func:`coco_detection_metrics`).

    The detector runs at ``min_conf`` (for the mAP curve); P/R/F1 use ``conf``. Detector class
    names are matched to GT names; KITTI types are mapped with :data:`KITTI_TO_COCO`.
    """
    det = _detector(model, {"conf": min_conf, **(options or {})})
    fmt, samples = L.read_detection_dataset(data)
    if limit:
        samples = samples[:limit]
    notes = ["mAP via faster-coco-eval (COCO protocol, 101-point interpolated AP)",
             f"P/R/F1 micro-averaged at IoU 0.5 for scores >= {conf}"]
    if fmt == "kitti":
        name_map = {**KITTI_TO_COCO, **(name_map or {})}
        notes.append("KITTI types mapped: " + ", ".join(f"{k}->{v}" for k, v in KITTI_TO_COCO.items()))
    if name_map:
        samples = [L.DetectionSample(s.image, s.width, s.height, s.xyxy, [name_map.get(n, n) for n in s.names],
                                     s.ignore | np.array([n == "DontCare" for n in s.names], bool))
                   for s in samples]
    preds = []
    for s in _progress(samples, "detect", len(samples), progress):
        d = det.detect(L.read_image(s.image))
        preds.append(Prediction(d.xyxy, d.confidence, [str(n) for n in d.class_name]))
    classes = None
    if fmt == "kitti":
        classes = sorted(set(KITTI_TO_COCO.values()))
    metrics = coco_detection_metrics(samples, preds, conf, classes)
    metrics["format"] = fmt
    metrics["model"] = str(getattr(det, "name", model))
    items = [{"image": s.image.name, "gt": int((~s.ignore).sum()), "detections": int((p.scores >= conf).sum())}
             for s, p in zip(samples, preds)]
    return EvalResult("detection", str(data), metrics, items, notes=notes)


# --------------------------------------------------------------------------- stereo

RANGE_EDGES_M = (0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 100.0)


def range_errors(pred_m: np.ndarray, gt_m: np.ndarray, edges: Sequence[float] = RANGE_EDGES_M
                 ) -> list[dict[str, Any]]:
    """Distance MAE / RMSE / median absolute error (m) per GT range bin ``[edges[i], edges[i+1])``.

    Seed 004 Table 4's bins 0-30 / 30-60 m are a coarser choice of ``edges``; empty bins are left out."""
    out = []
    err = pred_m - gt_m
    for lo, hi in itertools.pairwise(edges):
        m = (gt_m >= lo) & (gt_m < hi)
        if m.any():
            e = err[m]
            out.append({"range_m": [lo, hi], "n": int(m.sum()), "mae": float(np.mean(np.abs(e))),
                        "rmse": float(np.sqrt(np.mean(e**2))), "median_ae": float(np.median(np.abs(e)))})
    return out


def _central_median(depth_m: np.ndarray, box: Sequence[float], shrink: float) -> float:
    """Median of the finite values in the central ``shrink`` part of a pixel box (NaN if none)."""
    x1, y1, x2, y2 = (float(v) for v in box)
    cx, cy, hw, hh = (x1 + x2) / 2, (y1 + y2) / 2, (x2 - x1) * shrink / 2, (y2 - y1) * shrink / 2
    h, w = depth_m.shape
    r1, r2 = max(0, int(cy - hh)), min(h, math.ceil(cy + hh))
    c1, c2 = max(0, int(cx - hw)), min(w, math.ceil(cx + hw))
    patch = depth_m[r1:r2, c1:c2]
    patch = patch[np.isfinite(patch)]
    return float(np.median(patch)) if patch.size else math.nan


def _object_distances(detections: Any, disparity: Any, shrink: float = 0.5) -> np.ndarray:
    """Private fallback of ``clearway.stereo.object_distances``: median metric depth in the box centre."""
    z = disparity.depth_m()
    return np.array([_central_median(z, b, shrink) for b in detections.xyxy], np.float32)


def object_distance_errors(detections: Any, disparity: Any, gt_depth_m: np.ndarray, shrink: float = 0.5
                           ) -> list[dict[str, Any]]:
    """Per-object predicted vs GT distance (m): prediction from ``clearway.stereo.object_distances``
    (fallback: median stereo depth in the box centre), GT = median GT depth in the same central part
    (the DATA.md rule for LiDAR). Objects without GT or prediction are left out."""
    try:
        object_distances = _concept("clearway.stereo", "object_distances")
    except NotBuiltError:
        object_distances = _object_distances
    pred = np.asarray(object_distances(detections, disparity, shrink=shrink), np.float64)
    names = detections.class_name
    out = []
    for i, box in enumerate(detections.xyxy):
        g = _central_median(gt_depth_m, box, shrink)
        if math.isfinite(g) and math.isfinite(pred[i]):
            out.append({"class": str(names[i]), "xyxy": [round(float(v), 1) for v in box], "gt_m": g,
                        "pred_m": float(pred[i]), "error_m": float(pred[i] - g)})
    return out


def _disparity_fn(fn: Callable[..., Any] | None) -> Callable[..., Any]:
    """``fn(left, right, params, geometry)``: the given function, or SGBM with the pair's geometry."""
    if fn is not None:
        return lambda left, right, params, geometry: fn(left, right, params)
    compute = _concept("clearway.stereo", "compute_disparity")

    def sgbm(left: np.ndarray, right: np.ndarray, params: Any, geometry: Any) -> Any:
        geo = (1.0, 1.0, 0.0) if geometry is None else (geometry.focal_px, geometry.baseline_m, geometry.doffs)
        return compute(left, right, geo, config=params)

    return sgbm


def eval_stereo(data: str | Path, params: Any = None, disparity_fn: Callable[..., Any] | None = None,
                bad_thresholds: Sequence[float] = (1.0, 2.0, 3.0), limit: int | None = None,
                progress: bool = True, nonoccluded: bool = True, detector: Any = None,
                shrink: float = 0.5) -> EvalResult:
    """EPE, bad-N and coverage of a disparity method against GT, and metric distance MAE/RMSE by range.

    ``disparity_fn(left, right, params) -> Disparity`` (default ``clearway.stereo.compute_disparity``
    with ``params`` = the ``[stereo]`` config section). Errors are over pixels that have GT *and* a
    valid prediction; coverage is the share of GT pixels with a valid prediction. Middlebury's
    non-occluded mask is applied when ``nonoccluded``. With a ``detector`` (or a model name), the
    per-object distance error by range is scored too (:func:`object_distance_errors`).
    """
    fn = _disparity_fn(disparity_fn)
    det = _detector(detector, {}) if detector is not None else None
    samples = L.read_stereo_dataset(data)
    if limit:
        samples = samples[:limit]
    f_epe = _metric("clearway.metrics.stereo", "epe", _epe)
    f_bad = _metric("clearway.metrics.stereo", "bad_n", _bad_n)
    items, all_pred_m, all_gt_m, objects = [], [], [], []
    for s in _progress(samples, "stereo", len(samples), progress):
        left, right = L.read_image(s.left), L.read_image(s.right)
        disp = fn(left, right, params, s.geometry)
        gt = s.gt()
        if disp.values.shape != gt.shape:
            raise InputError(f"{s.name}: disparity {disp.values.shape} differs from GT {gt.shape}")
        has_gt = np.isfinite(gt) & (gt > 0)
        mask = s.gt_mask() if nonoccluded else None
        if mask is not None:
            has_gt &= mask
        both = has_gt & disp.valid
        p, g = disp.values[both], gt[both]
        row: dict[str, Any] = {"name": s.name, "gt_pixels": int(has_gt.sum()),
                               "coverage": float(both.sum() / has_gt.sum()) if has_gt.any() else None,
                               "epe": f_epe(p, g) if p.size else None}
        for n in bad_thresholds:
            row[f"bad{n:g}"] = f_bad(p, g, n) if p.size else None
        if s.geometry is not None and p.size:
            geo = s.geometry
            pred_m = geo.focal_px * geo.baseline_m / (p + geo.doffs)
            gt_m = geo.focal_px * geo.baseline_m / (g + geo.doffs)
            row["distance_mae_m"] = float(np.mean(np.abs(pred_m - gt_m)))
            row["distance_rmse_m"] = float(np.sqrt(np.mean((pred_m - gt_m) ** 2)))
            all_pred_m.append(pred_m)
            all_gt_m.append(gt_m)
        if det is not None and s.geometry is not None:
            geo = s.geometry
            with np.errstate(divide="ignore", invalid="ignore"):
                gt_m = np.where(np.isfinite(gt) & (gt + geo.doffs > 0), geo.focal_px * geo.baseline_m
                                / (gt + geo.doffs), np.nan)
            objs = object_distance_errors(det.detect(left), disp, gt_m, shrink)
            for o in objs:
                o["pair"] = s.name
            objects.extend(objs)
            row["objects"] = len(objs)
        if s.note:
            row["note"] = s.note
        items.append(row)
    metrics: dict[str, Any] = {"pairs": len(items)}
    for k in ("epe", "coverage", *[f"bad{n:g}" for n in bad_thresholds], "distance_mae_m", "distance_rmse_m"):
        vals = [r[k] for r in items if r.get(k) is not None]
        metrics[k] = float(np.mean(vals)) if vals else None
    ranges = range_errors(np.concatenate(all_pred_m), np.concatenate(all_gt_m)) if all_pred_m else []
    metrics["distance_by_range"] = ranges
    if det is not None:
        metrics["objects"] = len(objects)
        metrics["object_distance_by_range"] = (range_errors(np.array([o["pred_m"] for o in objects]),
                                                            np.array([o["gt_m"] for o in objects]),
                                                            (0.0, 10.0, 20.0, 30.0, 60.0, 100.0))
                                               if objects else [])
    notes = ["EPE / bad-N over pixels with GT and a valid prediction; coverage = valid share of GT pixels",
             "means over pairs; distance by range pools the pixels of every pair with a calibration"]
    return EvalResult("stereo", str(data), metrics, items, {"ranges": ranges, "objects": objects}, notes)


# --------------------------------------------------------------------------- synthetic scenes


def eval_scene(folder: str | Path, config: Any, progress: bool = True) -> list[EvalResult]:
    """Run the pipeline over a synthetic scene folder (``clearway.synthetic.read_scene``) and score
    its grids and decisions against the scene's navigation labels."""
    folder = Path(folder)
    scene = _concept("clearway.synthetic", "read_scene")(folder)
    frames = scene.frames() if callable(getattr(scene, "frames", None)) else scene.frames
    labels = getattr(scene, "labels", None)
    if labels is None or isinstance(labels, (str, Path)):
        labels = L.read_navigation_labels(labels or folder / "labels.jsonl")
    labels = [lab if isinstance(lab, L.NavLabel) else L._nav_label(dict(lab), str(folder), folder, False)
              for lab in labels]
    if not labels:
        raise InputError(f"{folder}: the scene has no labels")
    results = run_pipeline(config, frames, progress, len(labels))
    out = [eval_navigation(labels, results, str(folder))]
    if all(r.grid is not None and r.grid_raw is not None for r in results.values()):
        out.insert(0, eval_grid(labels, results, str(folder)))
    return out
