"""COCO detection JSON reader (``images``, ``annotations`` with ``bbox = [x, y, w, h]`` pixels, ``categories``).

Crowd annotations (``iscrowd: 1``) are skipped, as Ultralytics' own COCO converter does: they mark a
region of many objects, not one box. Problems name the JSON entry (``annotations[i]``, id) since JSON
entries have no useful line of their own; a JSON syntax error gives its line.
"""

from __future__ import annotations

import json
from pathlib import Path

from .model import Box, Dataset, Issue, Sample, check_box, image_size, ordered_classes


def read_coco(annotations: str | Path, images: str | Path | None = None) -> Dataset:
    """Read a COCO ``instances_*.json``; ``images`` is the folder the ``file_name`` entries are relative to
    (default: the JSON's folder, then its ``images/`` subfolder)."""
    path = Path(annotations)
    issues: list[Issue] = []
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        return Dataset([], [], [Issue(path, exc.lineno, f"invalid JSON: {exc.msg}")])
    except OSError as exc:
        return Dataset([], [], [Issue(path, 0, f"cannot read: {exc}")])
    if not isinstance(doc, dict) or not isinstance(doc.get("images"), list) \
            or not isinstance(doc.get("annotations"), list) or not isinstance(doc.get("categories"), list):
        return Dataset([], [], [Issue(path, 0, "not a COCO detection file: needs lists 'images', 'annotations' "
                                      "and 'categories'")])
    cats: dict[int, str] = {}
    for i, c in enumerate(doc["categories"]):
        try:
            cats[int(c["id"])] = str(c["name"])
        except (KeyError, TypeError, ValueError):
            issues.append(Issue(path, 0, f"categories[{i}] needs an integer 'id' and a 'name'"))
    roots = [Path(images)] if images else [path.parent, path.parent / "images"]
    by_id: dict[int, Sample] = {}
    for i, im in enumerate(doc["images"]):
        try:
            iid, fname = int(im["id"]), str(im["file_name"])
        except (KeyError, TypeError, ValueError):
            issues.append(Issue(path, 0, f"images[{i}] needs an integer 'id' and a 'file_name'"))
            continue
        found = next((r / fname for r in roots if (r / fname).is_file()), None)
        if found is None:
            issues.append(Issue(path, 0, f"images[{i}] (id {iid}): file '{fname}' not found in "
                                f"{', '.join(str(r) for r in roots)}"))
            continue
        w, h = im.get("width"), im.get("height")
        if not isinstance(w, int) or not isinstance(h, int) or w <= 0 or h <= 0:
            real = image_size(found)
            if real is None:
                issues.append(Issue(found, 0, "unreadable image"))
                continue
            w, h = real
        by_id[iid] = Sample(found, w, h)
    for i, a in enumerate(doc["annotations"]):
        where = f"annotations[{i}] (id {a.get('id') if isinstance(a, dict) else '?'})"
        if not isinstance(a, dict):
            issues.append(Issue(path, 0, f"{where} is not an object"))
            continue
        if a.get("iscrowd", 0) == 1:
            continue
        try:
            iid, cid = int(a["image_id"]), int(a["category_id"])
            x, y, bw, bh = (float(v) for v in a["bbox"])
        except (KeyError, TypeError, ValueError):
            issues.append(Issue(path, 0, f"{where} needs 'image_id', 'category_id' and a 4-number 'bbox'"))
            continue
        if cid not in cats:
            issues.append(Issue(path, 0, f"{where}: category_id {cid} is not in 'categories'"))
            continue
        sample = by_id.get(iid)
        if sample is None:
            if not any(int(im.get("id", -1)) == iid for im in doc["images"] if isinstance(im, dict)):
                issues.append(Issue(path, 0, f"{where}: image_id {iid} is not in 'images'"))
            continue
        box = check_box(Box(cats[cid], x, y, x + bw, y + bh), sample.width, sample.height, path, 0, issues)
        if box is not None:
            sample.boxes.append(box)
    samples = list(by_id.values())
    declared = [cats[k] for k in sorted(cats)]
    used = {b.name for s in samples for b in s.boxes}
    return Dataset(samples, ordered_classes(samples, [c for c in declared if c in used]), issues)
