"""``clearway eval distance``: per-object metric distance against KITTI 3-D labels.

What is compared, and why: the geometry stage estimates the distance ``Z`` of an object's **near face**
(where it touches the ground nearest to the camera; a stereo or LiDAR reading inside the box sees the
same surface, DATA.md). KITTI's ``label_2`` ``z`` is the centre of the 3-D box, about half a car length
(1.6-2.3 m) farther. The reference here is therefore the forward distance of the nearest bottom corner
of the labelled 3-D box (``x, z, l, w, rotation_y``); ``label z`` errors are reported beside it.

Objects: KITTI "moderate" (occlusion <= 1, truncation <= 0.3, box height >= 25 px) Car / Van / Truck /
Pedestrian / Cyclist / Person_sitting labels; with ``boxes="detector"`` each is matched to a detection
of a compatible COCO class at IoU >= 0.5 (greedy by IoU), otherwise the label's own 2-D box is used.
Estimates: monocular geometry alone (left image + calibration), the depth model alone (its metres, the
median in the central half of the box) and both combined, scored per range bin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..serialise import markdown_table, number_cell
from .runners import EvalResult, _progress

RANGES_M = ((0.0, 10.0), (10.0, 20.0), (20.0, 30.0), (30.0, 50.0))
KITTI_CLASSES = {"Car": "car", "Van": "car", "Truck": "truck", "Pedestrian": "person", "Person_sitting": "person",
                 "Cyclist": "cyclist"}
"""KITTI type -> the class whose size prior applies (Van boxes are scored with the car prior)."""
COMPATIBLE = {"car": {"car", "truck", "bus"}, "truck": {"truck", "car", "bus"}, "person": {"person"},
              "cyclist": {"person", "bicycle"}}
"""label class -> detector (COCO) classes that may match it."""
TARGET_GROUPS = {"car": ("Car", "Van"), "pedestrian": ("Pedestrian", "Person_sitting")}


def near_face_z(obj) -> float:
    """Forward distance (m) of the nearest bottom corner of a KITTI 3-D box (camera frame)."""
    _, w, length = obj.hwl
    z = obj.location[2]
    c, s = math.cos(obj.rotation_y), math.sin(obj.rotation_y)
    return float(min(z - s * dx + c * dz for dx in (length / 2, -length / 2) for dz in (w / 2, -w / 2)))


def moderate(obj) -> bool:
    return obj.type in KITTI_CLASSES and obj.occluded <= 1 and obj.truncated <= 0.3 and \
        (obj.xyxy[3] - obj.xyxy[1]) >= 25


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda r: (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])  # noqa: E731
    return inter / (area(a)[:, None] + area(b)[None, :] - inter + 1e-9)


def match(gt_xyxy: np.ndarray, gt_cls: Sequence[str], det_xyxy: np.ndarray, det_cls: Sequence[str],
          min_iou: float = 0.5) -> list[int]:
    """For each GT box the index of its detection (``-1`` = missed): greedy by IoU, compatible classes."""
    out = [-1] * len(gt_xyxy)
    if len(gt_xyxy) == 0 or len(det_xyxy) == 0:
        return out
    iou = _iou(np.asarray(gt_xyxy, np.float64), np.asarray(det_xyxy, np.float64))
    for i, gc in enumerate(gt_cls):
        ok = np.array([dc in COMPATIBLE.get(gc, {gc}) for dc in det_cls])
        iou[i, ~ok] = 0.0
    used: set[int] = set()
    for flat in np.argsort(-iou, axis=None):
        i, j = np.unravel_index(flat, iou.shape)
        if iou[i, j] < min_iou:
            break
        if out[i] < 0 and j not in used:
            out[i] = int(j)
            used.add(int(j))
    return out


def distance_table(rows: Sequence[dict[str, Any]], key: str, ref: str = "near_m") -> list[dict[str, Any]]:
    """Per range bin of ``ref``: n, unknown, MAE (m), median absolute and median relative error."""
    out = []
    for lo, hi in (*RANGES_M, (5.0, 50.0)):
        sel = [r for r in rows if lo <= r[ref] < hi]
        if not sel:
            continue
        pred = np.array([r[key] if r[key] is not None else np.nan for r in sel], np.float64)
        gt = np.array([r[ref] for r in sel], np.float64)
        ok = np.isfinite(pred)
        err = np.abs(pred[ok] - gt[ok])
        out.append({"range_m": [lo, hi], "n": len(sel), "unknown": int((~ok).sum()),
                    "mae": float(err.mean()) if ok.any() else math.nan,
                    "median_ae": float(np.median(err)) if ok.any() else math.nan,
                    "median_rel": float(np.median(err / gt[ok])) if ok.any() else math.nan,
                    "bias": float(np.median(pred[ok] - gt[ok])) if ok.any() else math.nan})
    return out


def eval_distance(data: str | Path, config: Any, detector: Any = None, depth_model: Any = None,
                  boxes: str = "detector", limit: int | None = None, progress: bool = True) -> EvalResult:
    """Score per-object distances on a KITTI object folder (``image_2/``, ``calib/``, ``label_2/``).

    ``config`` supplies the ``camera`` and ``geometry`` sections (``camera.calibration`` is replaced
    by each frame's ``calib`` file); ``detector`` (name/path or object with ``detect``) is needed for
    ``boxes="detector"``; ``depth_model`` adds the depth-model-alone and combined estimates.
    """
    from ..config import with_overrides
    from ..geometry.stage import GeometryStage
    from ..types import Detections, Frame, FrameResult
    from . import labels as L

    root = Path(data)
    if not (root / "label_2").is_dir() or not (root / "image_2").is_dir() or not (root / "calib").is_dir():
        raise InputError(f"{root}: distance evaluation needs a KITTI object folder with image_2/, calib/ and "
                         "label_2/ (3-D labels)")
    if boxes not in ("detector", "labels"):
        raise InputError(f"boxes must be 'detector' or 'labels', got {boxes!r}")
    det = None
    if boxes == "detector":
        if detector is None:
            raise InputError("distance evaluation with detector boxes needs --model (or use --boxes labels)")
        if hasattr(detector, "detect"):
            det = detector
        else:
            from ..detect import load_detector

            det = load_detector(detector, conf=0.25)
    dm = None
    if depth_model is not None:
        if hasattr(depth_model, "estimate"):
            dm = depth_model
        else:
            from ..depth import load_depth_estimator

            dm = load_depth_estimator(depth_model)
    label_files = sorted((root / "label_2").glob("*.txt"))[: limit or None]
    rows: list[dict[str, Any]] = []
    missed = 0
    for lab in _progress(label_files, "distance", len(label_files), progress):
        stem = lab.stem
        img_path = next((root / "image_2" / f"{stem}{e}" for e in (".png", ".jpg")
                         if (root / "image_2" / f"{stem}{e}").is_file()), None)
        calib = root / "calib" / f"{stem}.txt"
        if img_path is None or not calib.is_file():
            raise InputError(f"{lab}: no image_2/{stem}.png or calib/{stem}.txt beside it")
        image = L.read_image(img_path)
        h, w = image.shape[:2]
        objs = [o for o in L.read_kitti_labels(lab) if moderate(o)]
        if not objs:
            continue
        gt_xyxy = np.array([o.xyxy for o in objs], np.float64)
        gt_cls = [KITTI_CLASSES[o.type] for o in objs]
        if det is not None:
            dets = det.detect(image)
            idx = match(gt_xyxy, gt_cls, dets.xyxy, [str(n) for n in dets.class_name])
        else:
            dets = Detections(gt_xyxy, np.ones(len(objs)), np.arange(len(objs)),
                              {i: c for i, c in enumerate(gt_cls)})
            idx = list(range(len(objs)))
        cfg = with_overrides(config, {"camera": {"enabled": True, "calibration": str(calib),
                                                 "image_size": [w, h]}})
        depth = dm.estimate(image) if dm is not None else None
        variants: dict[str, Any] = {}
        for name, use_depth in (("geometry", False), ("combined", True)):
            if use_depth and depth is None:
                continue
            stage = GeometryStage(with_overrides(cfg, {"geometry": {"use_depth_model": use_depth}}))
            d = dets[np.arange(len(dets))] if len(dets) else dets
            r = FrameResult(Frame(image, index=0), detections=d,
                            depth=depth if use_depth else None)
            stage(r)
            variants[name] = r
        depth_alone = None
        if depth is not None and depth.metric_m is not None and len(dets):
            from ..reasoning.zones import sample_map

            sx, sy = depth.shape[1] / w, depth.shape[0] / h
            depth_alone = sample_map(depth.metric_m, dets.xyxy * np.array([sx, sy, sx, sy], np.float32), "median")
        for k, o in enumerate(objs):
            j = idx[k]
            if j < 0:
                missed += 1
            geo = variants["geometry"]
            rec = {"frame": stem, "type": o.type, "box": [round(float(v), 1) for v in o.xyxy],
                   "label_z_m": float(o.location[2]), "near_m": near_face_z(o), "matched": j >= 0,
                   "geometry_m": None, "sigma_m": None, "method": None, "depth_m": None, "combined_m": None,
                   "horizon_row": geo.extras["geometry"]["horizon_row"]}
            if j >= 0:
                gd = geo.detections
                rec["geometry_m"] = _num(gd.distance_m[j])
                rec["sigma_m"] = _num(gd.data["distance_sigma_m"][j])
                rec["method"] = str(gd.data["distance_method"][j])
                if depth_alone is not None:
                    rec["depth_m"] = _num(depth_alone[j])
                if "combined" in variants:
                    rec["combined_m"] = _num(variants["combined"].detections.distance_m[j])
            rows.append(rec)
    scored = [r for r in rows if r["matched"]]
    metrics: dict[str, Any] = {"boxes": boxes, "objects": len(rows), "matched": len(scored), "missed": missed,
                               "camera_height_m": config.camera.height_m, "horizon": config.camera.horizon}
    for group, types in (("all", tuple(KITTI_CLASSES)), *TARGET_GROUPS.items()):
        sel = [r for r in scored if r["type"] in types]
        metrics[group] = {est: distance_table(sel, f"{est}_m") for est in ("geometry", "depth", "combined")
                          if any(r[f"{est}_m"] is not None for r in sel)}
        metrics[group]["geometry_vs_label_z"] = distance_table(sel, "geometry_m", ref="label_z_m")
    target = [r for r in scored if r["type"] in TARGET_GROUPS["car"] + TARGET_GROUPS["pedestrian"]]
    t5 = [r for r in distance_table(target, "geometry_m") if r["range_m"] == [5.0, 50.0]]
    t20 = [r for r in distance_table(target, "geometry_m") if r["range_m"] == [20.0, 30.0]]
    metrics["target"] = {"median_rel_5_50": t5[0]["median_rel"] if t5 else math.nan,
                         "mae_20_30": t20[0]["mae"] if t20 else math.nan}
    notes = ["reference: forward distance of the nearest bottom corner of the labelled 3-D box (the near face); "
             "label z (box centre) errors under geometry_vs_label_z",
             "objects: KITTI moderate (occluded <= 1, truncated <= 0.3, height >= 25 px)",
             f"boxes: {'detector, matched at IoU >= 0.5' if boxes == 'detector' else 'the labels own 2-D boxes'}"]
    return EvalResult("distance", str(data), metrics, rows, notes=notes)


def _num(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def section(result: EvalResult) -> str:
    """Markdown tables of a distance evaluation."""

    f = number_cell
    m = result.metrics
    lines = [f"## distance: `{result.data}`", "",
             f"{m['matched']} of {m['objects']} labelled objects scored (boxes: {m['boxes']}); "
             f"camera height {m['camera_height_m']} m, horizon {m['horizon']}.", ""]
    for group in ("car", "pedestrian", "all"):
        g = m.get(group) or {}
        body = []
        for est, table in g.items():
            for r in table:
                body.append([est, f"{r['range_m'][0]:g}-{r['range_m'][1]:g}", r["n"], r["unknown"], f(r["mae"]),
                             f(r["median_ae"]), f(r["median_rel"], True), f(r["bias"])])
        if body:
            header = ["estimate", "range (m)", "n", "unknown", "MAE (m)", "median abs. (m)", "median rel.",
                      "median bias (m)"]
            lines += [f"**{group}**", "", markdown_table(header, body), ""]
    lines.append(f"Targets (cars + pedestrians, geometry alone): median relative error 5-50 m "
                 f"{f(m['target']['median_rel_5_50'], True)} (<= 10 %), MAE 20-30 m "
                 f"{f(m['target']['mae_20_30'])} m (<= 1.5 m).")
    lines += ["", markdown_table(["frame", "type", "near face (m)", "label z (m)", "geometry (m)", "sigma", "method",
                                  "depth model (m)", "combined (m)"],
                                 [[r["frame"], r["type"], f(r["near_m"]), f(r["label_z_m"]), f(r["geometry_m"]),
                                   f(r["sigma_m"]), r["method"] or "-", f(r["depth_m"]), f(r["combined_m"])]
                                  for r in result.items])]
    if result.notes:
        lines += ["", *[f"- {n}" for n in result.notes]]
    return "\n".join(lines) + "\n"
