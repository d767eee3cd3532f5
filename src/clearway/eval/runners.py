"""Evaluation runners, one per kind of ground truth: grid, navigation, depth, detection, stereo,
and the synthetic scene folder.

Each runner returns an :class:`EvalResult`: JSON-ready ``metrics``, per-item rows, the series
the report plots, and notes. Models and metrics are reached through the concepts' public APIs,
imported lazily: ``clearway.detect.load_detector``, ``clearway.depth.load_depth_estimator``,
``clearway.stereo.StereoMatcher`` / ``object_distances``, ``clearway.synthetic.read_scene`` and
``clearway.metrics.{grid,navigation,depth,stereo,detection}``. A runner also accepts a ready
object (detector, estimator, disparity function) so it can be driven directly.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..metrics import grid as grid_metrics
from ..metrics import navigation as nav_metrics
from ..serialise import jsonable
from ..types import FrameResult
from . import labels as L

log = logging.getLogger("clearway.eval")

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
        return {"kind": self.kind, "data": self.data, "metrics": jsonable(self.metrics), "items": jsonable(self.items),
                "notes": self.notes}


def _progress(it: Iterable[Any], desc: str, total: int | None = None, enabled: bool = True) -> Iterable[Any]:
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, desc=desc, total=total, unit="item", leave=False)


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
                if isinstance(rec, dict) and rec.get("kind", "frame") != "frame":
                    continue  # the run's start / end records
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
    from ..depth import load_depth_estimator

    return load_depth_estimator(model, **options)


def score_depth(depth: Any, gt_m: np.ndarray, scaling: str = "median") -> tuple[Any, np.ndarray]:
    """Score one :class:`~clearway.types.DepthMap` against metric GT with ``clearway.metrics.depth``.

    ``DepthMap.metric_m`` is scored when the model gives it, else ``nearness`` as inverse depth.
    Returns the :class:`~clearway.metrics.depth.DepthMetrics` and the (scaled) prediction in metres.
    """
    from ..metrics.depth import depth_metrics

    if depth.nearness.shape != gt_m.shape:
        raise InputError(f"depth map {depth.nearness.shape} differs from GT {gt_m.shape}")
    if depth.metric_m is not None:
        m = depth_metrics(depth.metric_m, gt_m, scaling=scaling)
        pred = depth.metric_m * m.scale
    else:
        m = depth_metrics(np.maximum(depth.nearness, 1e-3), gt_m, pred_kind="inverse", scaling=scaling)
        pred = m.scale / np.maximum(depth.nearness, 1e-3)
    return m, pred


def eval_depth(data: str | Path, model: Any = None, limit: int | None = None, progress: bool = True,
               include_unregistered: bool = False, options: Mapping[str, Any] | None = None,
               scaling: str = "median") -> EvalResult:
    """AbsRel, RMSE (m), delta1 and Spearman of a depth model against metric depth GT, per image and
    per group (outdoor / indoor / indoor-stereo), with ``clearway.metrics.depth.depth_metrics``.

    ``scaling="median"`` (default, the protocol for scale-ambiguous monocular depth) multiplies the
    prediction by ``median(gt) / median(pred)`` per image; ``"none"`` scores metric output as is.
    Pixels without GT are ignored; NYU raw (unregistered depth) is skipped unless ``include_unregistered``.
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
    items, scatter_gt, scatter_pred = [], [], []
    for s in _progress(samples, "depth", len(samples), progress):
        gt = s.gt()
        m, pred = score_depth(est.estimate(L.read_image(s.image)), gt, scaling)
        items.append({"name": s.name, "group": s.group, "gt_pixels": m.n, "abs_rel": m.abs_rel, "rmse": m.rmse,
                      "delta1": m.delta1, "spearman": m.spearman, "scale": m.scale})
        ok = np.isfinite(gt) & (gt > 0) & np.isfinite(pred)
        sg, sp = _subsample(gt[ok], pred[ok], 2000)
        scatter_gt.append(sg)
        scatter_pred.append(sp)
    keys = ("abs_rel", "rmse", "delta1", "spearman")

    def means(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {"images": len(rows), "gt_pixels": sum(r["gt_pixels"] for r in rows)}
        for k in keys:
            vals = [r[k] for r in rows if not math.isnan(r[k])]
            out[k] = float(np.mean(vals)) if vals else None
        return out

    metrics: dict[str, Any] = {**means(items), "model": str(getattr(est, "name", model)), "scaling": scaling}
    groups = sorted({r["group"] for r in items})
    if len(groups) > 1:
        metrics["groups"] = {g: means([r for r in items if r["group"] == g]) for g in groups}
    notes.append(f"clearway.metrics.depth.depth_metrics, scaling={scaling!r}; means over images; "
                 "Spearman = rank correlation of predicted vs GT depth")
    series = {"gt": np.concatenate(scatter_gt), "pred": np.concatenate(scatter_pred)}
    return EvalResult("depth", str(data), metrics, items, series, notes)


# --------------------------------------------------------------------------- detection

KITTI_TO_COCO = {"Car": "car", "Van": "car", "Truck": "truck", "Pedestrian": "person",
                 "Person_sitting": "person", "Cyclist": "person"}
"""KITTI label_2 types scored as COCO classes (``Misc``/``Tram`` are ignored; ``DontCare`` = ignore region)."""

VAL_OPTIONS = {"conf": 0.001, "iou": 0.7, "max_det": 300, "multi_label": True}
"""Detector options for mAP (the ``ultralytics val`` settings of the parity check in docs/detection.md)."""


@dataclass
class Prediction:
    """Detections of one image for scoring: pixel ``xyxy``, scores, class names."""

    xyxy: np.ndarray
    scores: np.ndarray
    names: list[str]


def _outside_ignore(xyxy: np.ndarray, ignore_xyxy: np.ndarray, min_ioa: float = 0.5) -> np.ndarray:
    """True for boxes that lie less than ``min_ioa`` of their area inside every ignore region."""
    if not len(xyxy) or not len(ignore_xyxy):
        return np.ones(len(xyxy), bool)
    tl = np.maximum(xyxy[:, None, :2], ignore_xyxy[None, :, :2])
    br = np.minimum(xyxy[:, None, 2:], ignore_xyxy[None, :, 2:])
    inter = np.prod(np.clip(br - tl, 0, None), axis=2)
    area = np.maximum(np.prod(xyxy[:, 2:] - xyxy[:, :2], axis=1), 1e-9)
    return (inter / area[:, None]).max(axis=1) < min_ioa


def coco_detection_metrics(samples: Sequence[L.DetectionSample], predictions: Sequence[Prediction],
                           conf: float = 0.25, classes: Sequence[str] | None = None) -> dict[str, Any]:
    """mAP@0.5 and mAP@0.5:0.95 (``clearway.metrics.detection.coco_map``, faster-coco-eval) and precision,
    recall, F1 at ``conf`` and IoU 0.5 (``clearway.metrics.detection.prf_at``).

    Classes are matched by name; only GT classes are scored (``classes`` restricts further). ``ignore``
    GT boxes (iscrowd, DontCare) are crowd regions for every scored class: COCOeval ignores detections
    on them, and for P/R/F1 detections lying at least half inside one are dropped.
    """
    from ..metrics.detection import GroundTruth, coco_map, prf_at
    from ..types import Detections

    if len(samples) != len(predictions):
        raise InputError(f"{len(predictions)} predictions for {len(samples)} images")
    gt_names = sorted({n for s in samples for n, ig in zip(s.names, s.ignore) if not ig})
    names = [n for n in gt_names if classes is None or n in classes]
    if not names:
        raise InputError("no ground-truth boxes of the evaluated classes")
    # predicted classes absent from the GT are false positives (COCOeval gives them no AP)
    extra = [] if classes is not None else sorted({n for p in predictions for n in p.names} - set(names))
    cat = {n: i + 1 for i, n in enumerate([*names, *extra])}
    gts, preds, kept = {}, {}, {}
    for i, (s, p) in enumerate(zip(samples, predictions)):
        key = f"{i:06d}"
        keep = np.array([n in names for n in s.names], bool) & ~s.ignore
        ign = s.xyxy[s.ignore]
        ids = [cat[n] for n in names]
        xyxy = np.concatenate([s.xyxy[keep], np.repeat(ign, len(ids), axis=0)])
        cls = np.concatenate([[cat[n] for n, k in zip(s.names, keep) if k], np.tile(ids, len(ign))])
        crowd = np.concatenate([np.zeros(int(keep.sum()), int), np.ones(len(ign) * len(ids), int)])
        gts[key] = GroundTruth(xyxy.reshape(-1, 4).astype(np.float32), cls.astype(np.int64), s.width, s.height, crowd)
        sel = np.array([n in cat for n in p.names], bool)
        det = Detections(np.asarray(p.xyxy, np.float32).reshape(-1, 4)[sel], np.asarray(p.scores)[sel],
                         [cat[n] for n, k in zip(p.names, sel) if k])
        preds[key] = det
        kept[key] = det[_outside_ignore(det.xyxy, ign)]
    n_gt = sum(int((g.iscrowd == 0).sum()) for g in gts.values())
    out: dict[str, Any] = {"images": len(samples), "gt_boxes": n_gt, "classes": names, "conf": conf}
    out.update(coco_map(gts, preds))
    prf = prf_at(gts, kept, conf=conf)
    out.update({k: prf[k] for k in ("precision", "recall", "f1", "tp", "fp", "fn")})
    return out


def _detector(model: Any, options: Mapping[str, Any]) -> Any:
    if model is None:
        raise InputError("detection evaluation needs --model (a detector name or path)")
    if hasattr(model, "detect"):
        return model
    from ..detect import load_detector

    return load_detector(model, **options)


def eval_detection(data: str | Path, model: Any = None, conf: float = 0.25, limit: int | None = None,
                   progress: bool = True, name_map: Mapping[str, str] | None = None,
                   options: Mapping[str, Any] | None = None, fmt: str = "auto") -> EvalResult:
    """Run a detector over a COCO / YOLO / KITTI dataset and score it (:func:`coco_detection_metrics`).

    A model name/path is loaded with ``clearway.detect.load_detector(model, **VAL_OPTIONS, **options)``
    (conf 0.001, NMS IoU 0.7, 300 detections, multi-label: the ``ultralytics val`` settings, so the
    mAP matches docs/detection.md); P/R/F1 count the detections with score >= ``conf``.
    KITTI types are mapped with :data:`KITTI_TO_COCO`.
    """
    det = _detector(model, {**VAL_OPTIONS, **(options or {})})
    fmt, samples = L.read_detection_dataset(data, fmt)
    if limit:
        samples = samples[:limit]
    notes = ["mAP: clearway.metrics.detection.coco_map (faster-coco-eval, COCO 101-point AP, maxDets 100)",
             f"P/R/F1: clearway.metrics.detection.prf_at at IoU 0.5 for scores >= {conf}"]
    if not hasattr(model, "detect"):
        notes.append("detector options: " + ", ".join(f"{k}={v}" for k, v in {**VAL_OPTIONS,
                                                                                 **(options or {})}.items()))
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
    classes = sorted(set(KITTI_TO_COCO.values())) if fmt == "kitti" else None
    metrics = coco_detection_metrics(samples, preds, conf, classes)
    metrics["format"] = fmt
    metrics["model"] = str(getattr(det, "name", model))
    items = [{"image": s.image.name, "gt": int((~s.ignore).sum()), "detections": int((p.scores >= conf).sum())}
             for s, p in zip(samples, preds)]
    return EvalResult("detection", str(data), metrics, items, notes=notes)


# --------------------------------------------------------------------------- stereo

RANGE_EDGES_M = (0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 100.0)
OBJECT_EDGES_M = (0.0, 10.0, 20.0, 30.0, 60.0, 100.0)


def range_errors(pred_m: np.ndarray, gt_m: np.ndarray, edges: Sequence[float] = RANGE_EDGES_M
                 ) -> list[dict[str, Any]]:
    """Rows of ``clearway.metrics.stereo.distance_metrics`` per GT range bin ``[edges[i], edges[i+1])``
    (``n``, ``unknown`` = NaN predictions, ``mae``, ``rmse`` in m) plus the median absolute error;
    empty bins are left out. Seed 004 Table 4's bins 0-30 / 30-60 m are a coarser ``edges``."""
    from ..metrics.stereo import distance_metrics

    pred_m, gt_m = np.asarray(pred_m, np.float64), np.asarray(gt_m, np.float64)
    bins = list(itertools.pairwise(edges))
    dm = distance_metrics(pred_m, gt_m, bins)
    out = []
    for lo, hi in bins:
        row = dm[f"{lo:g}-{hi:g}"]
        if row["n"]:
            sel = (gt_m >= lo) & (gt_m < hi) & np.isfinite(pred_m)
            out.append({"range_m": [lo, hi], "n": int(row["n"]), "unknown": int(row["unknown"]), "mae": row["mae"],
                        "rmse": row["rmse"],
                        "median_ae": float(np.median(np.abs(pred_m[sel] - gt_m[sel]))) if sel.any() else math.nan})
    return out


def object_distance_errors(detections: Any, disparity: Any, gt_depth_m: np.ndarray, shrink: float = 0.5,
                           min_valid_px: int = 20) -> list[dict[str, Any]]:
    """Per-object predicted vs GT distance (m): ``clearway.stereo.object_distances`` against the median
    GT depth in the same central part of the box (``clearway.stereo.distance.box_depth_median``, the
    DATA.md rule for LiDAR). Objects without GT are left out; an unknown prediction is ``NaN``."""
    from ..stereo import object_distances
    from ..stereo.distance import box_depth_median

    pred = np.asarray(object_distances(detections, disparity, shrink=shrink, min_valid_px=min_valid_px), np.float64)
    gt, _ = box_depth_median(gt_depth_m, detections.xyxy, shrink)
    names = detections.class_name
    return [{"class": str(names[i]), "xyxy": [round(float(v), 1) for v in box], "gt_m": float(gt[i]),
             "pred_m": float(pred[i]), "error_m": float(pred[i] - gt[i])}
            for i, box in enumerate(detections.xyxy) if math.isfinite(gt[i])]


def _ceil16(x: float) -> int:
    return int(16 * math.ceil(max(x, 16.0) / 16))


def _dataset_range(sample: L.StereoSample, gt: np.ndarray) -> int:
    geo = sample.geometry
    return _ceil16(geo.ndisp if geo is not None and geo.ndisp else float(np.nanmax(gt)))


def _disparity_fn(fn: Callable[..., Any] | None, params: Any, num_disparities: int | str | None
                  ) -> Callable[..., Any]:
    """``fn(left, right, sample, gt) -> Disparity``: the given function, or the configured matcher
    (``clearway.stereo.learned.make_matcher``: SGBM or a learned backend) with the ``[stereo]`` section
    ``params`` and the pair's geometry. ``num_disparities``: a number, ``"auto"`` = the dataset's range
    (Middlebury ``ndisp``, else the GT maximum) rounded up to 16, or None = the config's (its ``"auto"``
    = the calibration's ``ndisp`` or ``f*B/min_distance_m``; 64 for a pair without calibration)."""
    if fn is not None:
        return lambda left, right, sample, gt: fn(left, right, params)
    from ..config import StereoConfig
    from ..stereo.learned import make_matcher

    base = params if params is not None else StereoConfig()
    matchers: dict[tuple, Any] = {}

    def matcher(left: np.ndarray, right: np.ndarray, sample: L.StereoSample, gt: np.ndarray) -> Any:
        cfg = base
        geo = sample.geometry
        if num_disparities == "auto":
            cfg = base.model_copy(update={"num_disparities": _dataset_range(sample, gt)})
        elif num_disparities is not None:
            cfg = base.model_copy(update={"num_disparities": int(num_disparities)})
        elif geo is None and cfg.num_disparities == "auto":
            cfg = base.model_copy(update={"num_disparities": 64})  # no f*B to size the range with
        f, b, doffs = (1.0, 1.0, 0.0) if geo is None else (geo.focal_px, geo.baseline_m, geo.doffs)
        key = (cfg.num_disparities, f, b, doffs, geo.ndisp if geo is not None else None)
        if key not in matchers:  # one session per geometry (a learned model loads once)
            matchers[key] = make_matcher(f, b, doffs, cfg, geo.ndisp if geo is not None else None)
        return matchers[key].compute(left, right, allow_empty=True)

    return matcher


def _scores(disp_values: np.ndarray, disp_valid: np.ndarray, gt: np.ndarray, has_gt: np.ndarray,
            thresholds: Sequence[float]) -> dict[str, Any]:
    from ..metrics.stereo import disparity_metrics

    try:
        dm = disparity_metrics(disp_values, gt, disp_valid, has_gt, thresholds)
    except InputError as exc:
        return {"coverage": 0.0, "epe": None, "note": str(exc)}
    out = {"coverage": dm["coverage"], "epe": dm["epe"], **{f"bad{n:g}": dm[f"bad{n:g}"] for n in thresholds}}
    out.update({f"bad{n:g}_all": dm[f"bad{n:g}_all"] for n in thresholds})
    return out


def eval_stereo(data: str | Path, params: Any = None, disparity_fn: Callable[..., Any] | None = None,
                bad_thresholds: Sequence[float] = (1.0, 2.0, 3.0), limit: int | None = None,
                progress: bool = True, nonoccluded: bool = True, detector: Any = None,
                shrink: float = 0.5, num_disparities: int | str | None = None, baseline: bool = False) -> EvalResult:
    """EPE, bad-N and coverage (``clearway.metrics.stereo.disparity_metrics``) of a disparity method
    against GT, metric distance MAE/RMSE by range, and with a ``detector`` per-object distances.

    ``disparity_fn(left, right, params) -> Disparity`` replaces the configured matcher (``params`` =
    the ``[stereo]`` config section: SGBM or a learned backend). ``bad{N}`` is over pixels with GT
    *and* a valid prediction (holes are not errors, they are reported as coverage, the share of GT
    pixels with a valid prediction); ``bad{N}_all`` counts holes as bad. Middlebury's non-occluded mask
    is applied when ``nonoccluded``. With ``baseline`` the plain OpenCV SGBM reference
    (``clearway.stereo.disparity.plain_sgbm``, same disparity range) is scored on the same pairs in
    the same run (``baseline_*`` keys). A pair whose GT exceeds the searched range gets a
    ``range_warning``.
    """
    from ..stereo.disparity import plain_sgbm
    from ..stereo.distance import depth_from_disparity

    fn = _disparity_fn(disparity_fn, params, num_disparities)
    det = _detector(detector, {}) if detector is not None else None
    samples = L.read_stereo_dataset(data)
    if limit:
        samples = samples[:limit]
    items, all_pred_m, all_gt_m, objects = [], [], [], []
    warnings_: list[str] = []
    for s in _progress(samples, "stereo", len(samples), progress):
        left, right = L.read_image(s.left), L.read_image(s.right)
        gt = s.gt()
        t0 = time.perf_counter()
        disp = fn(left, right, s, gt)
        elapsed = time.perf_counter() - t0
        if disp.values.shape != gt.shape:
            raise InputError(f"{s.name}: disparity {disp.values.shape} differs from GT {gt.shape}")
        has_gt = np.isfinite(gt) & (gt > 0)
        mask = s.gt_mask() if nonoccluded else None
        if mask is not None:
            has_gt &= mask
        row: dict[str, Any] = {"name": s.name, "gt_pixels": int(has_gt.sum()), "time_s": elapsed}
        row.update(_scores(disp.values, disp.valid, gt, has_gt, bad_thresholds))
        nd = disp.num_disparities
        if nd is not None:
            row["num_disparities"] = int(nd)
            gt_max = float(np.max(gt[has_gt])) if has_gt.any() else 0.0
            if gt_max > nd:
                msg = (f"{s.name}: ground truth reaches {gt_max:.1f} px but only {nd} disparities were searched "
                       f"(raise stereo.num_disparities or lower stereo.min_distance_m)")
                row["range_warning"] = msg
                warnings_.append(msg)
                log.warning(msg)
        if baseline:
            t0 = time.perf_counter()
            ref_d, ref_v = plain_sgbm(left, right, int(nd or _dataset_range(s, gt)))
            row["baseline_time_s"] = time.perf_counter() - t0
            row.update({f"baseline_{k}": v for k, v in _scores(ref_d, ref_v, gt, has_gt, bad_thresholds).items()})
        both = has_gt & disp.valid
        if s.geometry is not None and both.any():
            geo = s.geometry
            pred_m = depth_from_disparity(disp.values[both], geo.focal_px, geo.baseline_m, geo.doffs)
            gt_m = depth_from_disparity(gt[both], geo.focal_px, geo.baseline_m, geo.doffs)
            row["distance_mae_m"] = float(np.mean(np.abs(pred_m - gt_m)))
            row["distance_rmse_m"] = float(np.sqrt(np.mean((pred_m - gt_m) ** 2)))
            row["distance_median_ae_m"] = float(np.median(np.abs(pred_m - gt_m)))
            all_pred_m.append(pred_m)
            all_gt_m.append(gt_m)
        if det is not None and s.geometry is not None:
            geo = s.geometry
            gt_depth = depth_from_disparity(gt, geo.focal_px, geo.baseline_m, geo.doffs)  # all GT, occluded too
            objs = object_distance_errors(det.detect(left), disp, gt_depth, shrink)
            for o in objs:
                o["pair"] = s.name
            objects.extend(objs)
            row["objects"] = len(objs)
        if s.note and "note" not in row:
            row["note"] = s.note
        items.append(row)
    metrics: dict[str, Any] = {"pairs": len(items)}
    keys = ["epe", "coverage", *[f"bad{n:g}" for n in bad_thresholds], *[f"bad{n:g}_all" for n in bad_thresholds],
            "distance_mae_m", "distance_rmse_m", "time_s"]
    if baseline:
        keys += [f"baseline_{k}" for k in ("epe", "coverage", *[f"bad{n:g}" for n in bad_thresholds],
                                           *[f"bad{n:g}_all" for n in bad_thresholds], "time_s")]
    for k in keys:
        vals = [r[k] for r in items if r.get(k) is not None]
        metrics[k] = float(np.mean(vals)) if vals else None
    ranges = range_errors(np.concatenate(all_pred_m), np.concatenate(all_gt_m)) if all_pred_m else []
    metrics["distance_by_range"] = ranges
    if det is not None:
        metrics["objects"] = len(objects)
        metrics["object_distance_by_range"] = (range_errors(np.array([o["pred_m"] for o in objects]),
                                                            np.array([o["gt_m"] for o in objects]), OBJECT_EDGES_M)
                                               if objects else [])
    notes = ["clearway.metrics.stereo: EPE / bad-N over pixels with GT and a valid prediction (holes excluded, "
             "reported as coverage = valid share of GT pixels); 'bad-2 all' counts holes as bad",
             "means over pairs; distance by range pools the pixels of every pair with a calibration"]
    if disparity_fn is None:
        method = getattr(params, "method", "sgbm") if params is not None else "sgbm"
        ndesc = num_disparities if num_disparities is not None else getattr(params, "num_disparities", "auto")
        notes.append(f"disparity: stereo.method = {method}, num_disparities {ndesc}")
    if baseline:
        notes.append("baseline: plain cv2.StereoSGBM (MODE_SGBM_3WAY, grey, blockSize 5, P1 = 8*25, P2 = 32*25, "
                     "uniquenessRatio 10, speckleWindowSize 100, speckleRange 2), same disparity range, same run")
    notes += warnings_
    return EvalResult("stereo", str(data), metrics, items, {"ranges": ranges, "objects": objects}, notes)


# --------------------------------------------------------------------------- synthetic scenes

def scene_labels(scene: Any) -> list[L.NavLabel]:
    """Navigation labels of a :class:`clearway.synthetic.Scene`: GT grid per frame, and scenario
    ``nuisance`` / ``clean`` by whether a ``clearway.synthetic.summary.HARD_NUISANCES`` nuisance hits it."""
    from ..synthetic.summary import HARD_NUISANCES

    return [L.NavLabel(fr.navigation.frame, fr.navigation.obstacle_visible, fr.navigation.safe,
                       fr.navigation.direction, np.asarray(fr.grid.occupancy, bool),
                       "nuisance" if set(fr.nuisances) & HARD_NUISANCES else "clean")
            for fr in scene.frames]


def scene_config(config: Any, scene: Any, folder: str | Path) -> Any:
    """``config`` with the scene's stereo calibration (``camera.yaml``) and GT grid size/range switched on."""
    from ..config import with_overrides

    return with_overrides(config, {
        "stereo": {"enabled": True, "calibration": str(Path(folder) / "camera.yaml"), "rectified": True},
        "grid": {"rows": scene.rules.rows, "cols": scene.rules.cols, "max_range_m": scene.rules.range_m}})


def eval_scene(folder: str | Path, config: Any, progress: bool = True, stereo: bool = True) -> list[EvalResult]:
    """Run the pipeline over a synthetic scene folder (``clearway.synthetic.read_scene``) and score its
    raw vs smoothed grids and its decisions against the scene's GT (per scenario nuisance / clean).

    With ``stereo`` the scene's calibration and grid size are applied (:func:`scene_config`)."""
    from ..synthetic import read_scene

    scene = read_scene(folder)
    labels = scene_labels(scene)
    if not labels:
        raise InputError(f"{folder}: the scene has no frames")
    cfg = scene_config(config, scene, folder) if stereo else config
    results = run_pipeline(cfg, scene.stereo_frames(), progress, len(labels))
    out = [eval_navigation(labels, results, str(folder))]
    if all(r.grid is not None and r.grid_raw is not None for r in results.values()):
        out.insert(0, eval_grid(labels, results, str(folder)))
    return out
