"""Float vs int8 on the validation split: mAP50 (YOLO), cell and centroid metrics (FOMO and YOLO).

* ``map50`` / ``map50_95``: COCO evaluation (faster-coco-eval) of the detector run at ``conf=0.001``.
* cells: the pipeline's obstacle grid (``rows x cols``, default 6 x 8). Predicted grid: YOLO boxes with
  ``conf >= grid_conf`` through :func:`~clearway.grid.projection.project_boxes`, FOMO score map through
  :func:`~clearway.grid.projection.project_score_map` at ``grid_conf``; ground-truth grid: the labelled
  boxes through ``project_boxes``. Precision / recall / F1 over every cell of every image. ``cell_centroid``:
  the same prediction against the cells that hold a labelled box's centre -- what a centroid model
  (FOMO) is trained to mark; a big box covers many cells but has one centre.
* centroids (FOMO; YOLO box centres likewise): a predicted centroid is right when it lies inside a not
  yet matched labelled box of its class (:func:`clearway.train.fomo_targets.match_centroids`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..datasets.yolo import read_yolo
from ..errors import InputError


@dataclass
class ModelScores:
    model: str
    family: str
    images: int
    map50: float | None = None
    map50_95: float | None = None
    cell: dict[str, float] = field(default_factory=dict)
    cell_centroid: dict[str, float] = field(default_factory=dict)
    centroid: dict[str, float] = field(default_factory=dict)


def _prf(tp: int, fp: int, fn: int) -> dict[str, float]:
    from ..train.fomo_targets import prf

    return prf(tp, fp, fn)


def evaluate_model(model: str | Path, data: str | Path, split: str = "val", *, rows: int = 6, cols: int = 8,
                   grid_conf: float | None = None, limit: int | None = None) -> ModelScores:
    """Score one exported model on ``split`` of a YOLO ``data.yaml`` (see the module docstring)."""
    from ..detect.factory import load_detector
    from ..grid.projection import project_boxes, project_score_map
    from ..metrics.detection import GroundTruth, coco_map
    from ..train.fomo_targets import match_centroids

    ds, splits = read_yolo(data)
    if not splits.get(split):
        raise InputError(f"{data}: no '{split}' split to evaluate on")
    by_path = {s.image: s for s in ds.samples}
    probe = load_detector(model, conf=0.5)
    family = probe.family
    conf_grid = grid_conf if grid_conf is not None else (0.5 if family == "fomo" else 0.25)
    det = load_detector(model, conf=conf_grid if family == "fomo" else 0.001)
    # the detector's class ids -> dataset class names
    name_to_det = {v: k for k, v in det.model_names.items()} if hasattr(det, "model_names") else \
        {v: k for k, v in det.names.items()}
    gts, preds = {}, {}
    ctp = cfp = cfn = 0
    cells_p, cells_t, cells_c = [], [], []
    for p in splits[split][:limit]:
        s = by_path.get(p)
        img = cv2.imread(str(p), cv2.IMREAD_COLOR) if s is not None else None
        if img is None:
            continue
        h, w = img.shape[:2]
        gxy = np.array([[b.x1, b.y1, b.x2, b.y2] for b in s.boxes], np.float32).reshape(-1, 4)
        gcls = np.array([name_to_det.get(b.name, -1) for b in s.boxes], np.int64)
        d = det(img)
        key = str(p)
        gts[key] = GroundTruth(gxy, gcls, w, h)
        preds[key] = d
        truth = project_boxes(gxy, (float(w), float(h)), rows, cols, 0.0)
        centre_cells = np.zeros((rows, cols), bool)
        for x1, y1, x2, y2 in gxy:
            r = min(rows - 1, int((y1 + y2) / 2 / h * rows))
            c = min(cols - 1, int((x1 + x2) / 2 / w * cols))
            centre_cells[r, c] = True
        cells_c.append(centre_cells)
        if family == "fomo":
            pred_cells = project_score_map(det.score_map, rows, cols, conf_grid, "max")
        else:
            keep = d.confidence >= conf_grid
            pred_cells = project_boxes(d.xyxy[keep], (float(w), float(h)), rows, cols, 0.0)
            d = d[keep]
        cells_p.append(pred_cells)
        cells_t.append(truth)
        cen = [(int(c), float((b[0] + b[2]) / 2), float((b[1] + b[3]) / 2)) for b, c in zip(d.xyxy, d.class_id)]
        gt5 = np.concatenate([gcls[:, None].astype(np.float64), gxy.astype(np.float64)], 1)
        t, f, n = match_centroids(cen, gt5)
        ctp, cfp, cfn = ctp + t, cfp + f, cfn + n
    if not gts:
        raise InputError(f"no readable image in the '{split}' split of {data}")
    pc, tc, cc = np.stack(cells_p), np.stack(cells_t), np.stack(cells_c)

    def cells(truth: np.ndarray) -> dict[str, float]:
        return _prf(int((pc & truth).sum()), int((pc & ~truth).sum()), int((~pc & truth).sum())) | {"conf": conf_grid}

    out = ModelScores(str(model), family, len(gts), cell=cells(tc), cell_centroid=cells(cc),
                      centroid=_prf(ctp, cfp, cfn))
    if family != "fomo":
        m = coco_map(gts, preds)
        out.map50, out.map50_95 = m["map50"], m["map50_95"]
    return out


def _fmt(x: float | None) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f}"


def markdown(scores: list[ModelScores], data: str, split: str) -> str:
    """A Markdown table of the scores (one row per model)."""
    lines = [f"Validation split `{split}` of `{data}`; cells on the 6 x 8 grid.", "",
             "| model | family | images | mAP50 | mAP50-95 | cell P | cell R | cell F1 | centre-cell F1 | centroid P "
             "| centroid R |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in scores:
        lines.append(f"| `{Path(s.model).name}` | {s.family} | {s.images} | {_fmt(s.map50)} | {_fmt(s.map50_95)} | "
                     f"{_fmt(s.cell.get('precision'))} | {_fmt(s.cell.get('recall'))} | {_fmt(s.cell.get('f1'))} | "
                     f"{_fmt(s.cell_centroid.get('f1'))} | "
                     f"{_fmt(s.centroid.get('precision'))} | {_fmt(s.centroid.get('recall'))} |")
    for s in scores[1:]:
        if scores[0].map50 is not None and s.map50 is not None:
            lines += ["", f"`{Path(s.model).name}` - float mAP50: {s.map50 - scores[0].map50:+.3f}"]
        a, b = scores[0].cell.get("f1"), s.cell.get("f1")
        if a is not None and b is not None and not (math.isnan(a) or math.isnan(b)):
            lines += ["", f"`{Path(s.model).name}` - float cell F1: {b - a:+.3f}"]
    return "\n".join(lines) + "\n"


def write_report(scores: list[ModelScores], out_dir: Path, data: str, split: str, extra_md: str = "") -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "export_report.json").write_text(json.dumps([s.__dict__ for s in scores], indent=2, default=str))
    md = out_dir / "export_report.md"
    md.write_text(markdown(scores, data, split) + extra_md)
    return md


def detector_snippet(model: Path, family: str, names: list[str], imgsz: int | None, conf: float) -> str:
    """A config file with the ``[detector]`` keys that make ``model`` run in any preset
    (``clearway run --preset pi --config <this>``): the preset's own model family, input size, class
    filter and grayscale switch are replaced."""
    classes = ", ".join(json.dumps(n) for n in names)
    lines = ["# clearway config: this exported model in any preset (clearway run --preset NAME --config FILE)",
             "[detector]", "enabled = true", f"model = {json.dumps(str(model.resolve()))}", 'family = "auto"',
             f"conf = {conf}", f"classes = [{classes}]", "grayscale = false"]
    if imgsz and family != "fomo":
        lines.append(f"input_size = {imgsz}")
    return "\n".join(lines) + "\n"


def model_summary(model: Path) -> dict[str, Any]:
    """Family, class names (detector ids in order) and input side of an exported model."""
    from ..detect.base import input_layout
    from ..detect.factory import load_detector

    d = load_detector(model)
    _, h, _ = input_layout(d.session.inputs[0])
    return {"family": d.family, "names": [n for k, n in sorted(d.names.items())], "input": h}
