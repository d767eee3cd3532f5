"""``check``: counts, box statistics and every broken file or label of a YOLO dataset.

Box statistics are in pixels of the source image (width, height: min / median / max) plus the share
of the image area (median) and boxes smaller than 8 px on a side (too small for a stride-8 head).
Leaks: near-duplicate groups (:mod:`.split` rules) whose images sit in more than one split.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model import IMAGE_SUFFIXES, Issue
from .split import leaked_groups
from .yolo import label_path, read_yolo


@dataclass
class CheckReport:
    classes: list[str]
    images: dict[str, int]
    boxes: dict[str, dict[str, int]]
    empty_images: int
    box_stats: dict[str, float]
    issues: list[Issue] = field(default_factory=list)
    leaks: dict[str, set[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.issues and not self.leaks

    def lines(self) -> list[str]:
        out = [f"classes ({len(self.classes)}): {', '.join(self.classes)}"]
        out.append("images: " + ", ".join(f"{s} {n}" for s, n in self.images.items())
                   + f"; without any box {self.empty_images}")
        for s, per in self.boxes.items():
            out.append(f"boxes {s}: " + ", ".join(f"{c} {n}" for c, n in per.items()))
        if self.box_stats:
            b = self.box_stats
            out.append(f"box size px: width {b['w_min']:.0f} / {b['w_median']:.0f} / {b['w_max']:.0f}, "
                       f"height {b['h_min']:.0f} / {b['h_median']:.0f} / {b['h_max']:.0f} (min / median / max); "
                       f"median area {100 * b['area_median']:.2f} % of the image; "
                       f"{b['tiny']:.0f} boxes under 8 px on a side")
        for k, v in sorted(self.leaks.items()):
            out.append(f"leak: near-duplicate group '{k}' is in {', '.join(sorted(v))}")
        out += [f"problem: {i}" for i in self.issues]
        out.append(f"{len(self.issues)} problem(s), {len(self.leaks)} leaked group(s)")
        return out


def check_dataset(source: str | Path, block: int = 1) -> CheckReport:
    """Check a YOLO dataset (folder or ``data.yaml``)."""
    ds, splits = read_yolo(source)
    issues = list(ds.issues)
    by_image = {s.image: s for s in ds.samples}
    images: dict[str, int] = {}
    boxes: dict[str, dict[str, int]] = {}
    assignment: dict[str, str] = {}
    for split, paths in splits.items():
        images[split] = len(paths)
        per = {c: 0 for c in ds.classes}
        for p in paths:
            s = by_image.get(p)
            if s is None:
                continue
            assignment.setdefault(p.name, split)
            if assignment[p.name] != split:
                issues.append(Issue(p, 0, f"image is in both {assignment[p.name]} and {split}"))
            for b in s.boxes:
                per[b.name] += 1
        boxes[split] = per
    # label files without an image (typos, deleted images)
    label_dirs = {label_path(p).parent for p in by_image}
    for d in sorted(label_dirs):
        if d.is_dir():
            for txt in sorted(d.glob("*.txt")):
                img_dir = Path(str(d).replace("labels", "images"))
                if not any((img_dir / (txt.stem + s)).is_file() for s in IMAGE_SUFFIXES):
                    issues.append(Issue(txt, 0, "label file without an image"))
    ws = np.array([b.w for s in ds.samples for b in s.boxes], float)
    hs = np.array([b.h for s in ds.samples for b in s.boxes], float)
    areas = np.array([b.w * b.h / (s.width * s.height) for s in ds.samples for b in s.boxes], float)
    stats: dict[str, float] = {}
    if ws.size:
        stats = {"w_min": ws.min(), "w_median": float(np.median(ws)), "w_max": ws.max(), "h_min": hs.min(),
                 "h_median": float(np.median(hs)), "h_max": hs.max(), "area_median": float(np.median(areas)),
                 "tiny": float(((ws < 8) | (hs < 8)).sum())}
    return CheckReport(ds.classes, images, boxes, sum(not s.boxes for s in ds.samples), stats, issues,
                       leaked_groups(assignment, block) if len(splits) > 1 else {})
