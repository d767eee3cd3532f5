"""Udacity self-driving-car CSV reader (seed 002): one row per box, pixel corners, columns found by header.

Accepted headers (case-insensitive, any order): the image in ``frame`` / ``filename`` / ``image``;
corners ``xmin, xmax, ymin, ymax``; the class in ``class_id`` (integer, named by ``class_names``:
Kaggle's ``labels_train.csv`` / ``labels_trainval.csv`` use 1 car, 2 truck, 3 pedestrian, 4 bicyclist,
5 light) or ``class`` / ``label`` (a name, as in the CrowdAI ``labels.csv`` variant
``xmin,ymin,xmax,ymax,Frame,Label,Preview URL``). Problems carry the CSV line number.
"""

from __future__ import annotations

import csv
from pathlib import Path

from .model import Box, Dataset, Issue, Sample, check_box, image_size, ordered_classes

UDACITY_CLASSES = {1: "car", 2: "truck", 3: "pedestrian", 4: "bicyclist", 5: "light"}
_FILE_COLS = ("frame", "filename", "image", "file")
_CLASS_ID_COLS = ("class_id", "classid", "category_id")
_CLASS_NAME_COLS = ("class", "label", "class_name", "name")


def read_udacity_csv(csv_path: str | Path, images: str | Path | None = None,
                     class_names: dict[int, str] | None = None) -> Dataset:
    """Read the CSV; ``images`` is the folder of the frames (default: ``images/`` beside the CSV, else its folder)."""
    path = Path(csv_path)
    names = dict(UDACITY_CLASSES if class_names is None else class_names)
    if images:
        roots = [Path(images)]
    else:
        roots = [path.parent / "images", path.parent]
    issues: list[Issue] = []
    samples: dict[str, Sample] = {}
    missing: set[str] = set()
    try:
        fh = path.open(newline="")
    except OSError as exc:
        return Dataset([], [], [Issue(path, 0, f"cannot read: {exc}")])
    with fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if not header:
            return Dataset([], [], [Issue(path, 1, "empty CSV")])
        cols = {h.strip().lower(): i for i, h in enumerate(header)}
        fcol = next((cols[c] for c in _FILE_COLS if c in cols), None)
        corner = [cols.get(c) for c in ("xmin", "ymin", "xmax", "ymax")]
        idcol = next((cols[c] for c in _CLASS_ID_COLS if c in cols), None)
        namecol = next((cols[c] for c in _CLASS_NAME_COLS if c in cols), None)
        if fcol is None or None in corner or (idcol is None and namecol is None):
            return Dataset([], [], [Issue(path, 1, "header must name the image (frame/filename), xmin, xmax, ymin, "
                                          f"ymax and class_id or class; got {','.join(header)}")])
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) < len(header):
                issues.append(Issue(path, line, f"expected {len(header)} columns, got {len(row)}"))
                continue
            frame = row[fcol].strip()
            try:
                x1, y1, x2, y2 = (float(row[c]) for c in corner)  # type: ignore[index]
            except ValueError:
                issues.append(Issue(path, line, "xmin/ymin/xmax/ymax are not numbers"))
                continue
            if idcol is not None:
                try:
                    cid = int(float(row[idcol]))
                except ValueError:
                    issues.append(Issue(path, line, f"class_id '{row[idcol]}' is not an integer"))
                    continue
                if cid not in names:
                    issues.append(Issue(path, line, f"class_id {cid} has no name (known: "
                                        f"{', '.join(f'{k}={v}' for k, v in sorted(names.items()))})"))
                    continue
                cname = names[cid]
            else:
                cname = row[namecol].strip()  # type: ignore[index]
                if not cname:
                    issues.append(Issue(path, line, "empty class name"))
                    continue
            sample = samples.get(frame)
            if sample is None:
                if frame in missing:
                    continue
                found = next((r / frame for r in roots if (r / frame).is_file()), None)
                size = image_size(found) if found else None
                if found is None or size is None:
                    missing.add(frame)
                    issues.append(Issue(path, line, f"image '{frame}' " + ("not found in " + ", ".join(
                        str(r) for r in roots) if found is None else "is unreadable")))
                    continue
                sample = samples[frame] = Sample(found, *size)
            box = check_box(Box(cname, x1, y1, x2, y2), sample.width, sample.height, path, line, issues)
            if box is not None:
                sample.boxes.append(box)
    declared = [names[k] for k in sorted(names)] if idcol is not None else None
    found_samples = list(samples.values())
    used = {b.name for s in found_samples for b in s.boxes}
    return Dataset(found_samples, ordered_classes(found_samples, [c for c in (declared or []) if c in used]), issues)
