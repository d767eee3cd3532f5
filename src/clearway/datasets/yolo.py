"""YOLO (Ultralytics) detection datasets: read a folder or ``data.yaml``, write one.

Label line: ``class cx cy w h``, all normalised to the image size (0..1), one ``.txt`` per image under
``labels/`` mirroring ``images/``; a polygon line (``class x1 y1 x2 y2 ...``, segmentation) is read as its
bounding box. The layout written by :func:`write_yolo`::

    out/images/<name>.jpg     out/labels/<name>.txt     out/train.txt val.txt test.txt     out/data.yaml

``data.yaml`` has no ``path`` key (the dataset can be moved): paths are relative to the YAML's folder and
:func:`resolved_data_yaml` makes the absolute copy Ultralytics needs.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from ..errors import InputError
from .model import IMAGE_SUFFIXES, Box, Dataset, Issue, Sample, sized_sample

SPLITS = ("train", "val", "test")


def _names(raw: Any, where: Path) -> list[str]:
    if isinstance(raw, Mapping):
        try:
            ids = sorted(int(k) for k in raw)
        except (TypeError, ValueError):
            raise InputError(f"{where}: 'names' keys must be integer class ids") from None
        if ids != list(range(len(ids))):
            raise InputError(f"{where}: 'names' ids must be 0..{len(ids) - 1} without gaps, got {ids}")
        return [str(raw[k] if k in raw else raw[str(k)]) for k in ids]
    if isinstance(raw, (list, tuple)) and all(isinstance(n, (str, int)) for n in raw):
        return [str(n) for n in raw]
    raise InputError(f"{where}: 'names' must be a list of class names or a mapping id -> name")


def load_data_yaml(path: str | Path) -> dict[str, Any]:
    """Read a ``data.yaml``; the result has ``names`` (list) and absolute ``root``/split entries."""
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc}") from None
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", -1) + 1
        raise InputError(f"{p}:{line}: invalid YAML: {exc}") from None
    if not isinstance(doc, dict) or "names" not in doc:
        raise InputError(f"{p}: a data.yaml needs 'names' (and 'train'/'val' image paths)")
    root = Path(doc["path"]) if doc.get("path") else Path(".")
    if not root.is_absolute():
        root = (p.parent / root).resolve()
    out = dict(doc)
    out["names"] = _names(doc["names"], p)
    out["root"] = root
    return out


def _split_images(root: Path, entry: Any) -> list[Path]:
    """Image paths of one split entry: a folder, a ``.txt`` list or a list of either."""
    entries = entry if isinstance(entry, (list, tuple)) else [entry]
    images: list[Path] = []
    for e in entries:
        p = Path(str(e))
        p = p if p.is_absolute() else root / p
        if p.is_dir():
            images += sorted(q for q in p.rglob("*") if q.suffix.lower() in IMAGE_SUFFIXES)
        elif p.suffix == ".txt" and p.is_file():
            for raw in p.read_text().splitlines():
                raw = raw.strip()
                if raw:
                    q = Path(raw)
                    images.append(q if q.is_absolute() else (p.parent / q).resolve())
        else:
            raise InputError(f"split entry '{e}' is neither a folder nor a .txt list (looked at {p})")
    return images


def label_path(image: Path) -> Path:
    """Ultralytics' rule: the last ``images`` folder in the path becomes ``labels``, suffix ``.txt``."""
    parts = list(image.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            return Path(*parts).with_suffix(".txt")
    return image.with_suffix(".txt")


def read_label_file(txt: Path, names: list[str], width: int, height: int, issues: list[Issue]) -> list[Box]:
    """Parse one YOLO label file into pixel boxes, appending an :class:`Issue` for each bad line."""
    boxes: list[Box] = []
    try:
        text = txt.read_text(errors="replace")
    except OSError as exc:
        issues.append(Issue(txt, 0, f"cannot read: {exc}"))
        return boxes
    for n, raw in enumerate(text.splitlines(), 1):
        parts = raw.split()
        if not parts:
            continue
        if len(parts) < 5 or (len(parts) > 5 and (len(parts) - 1) % 2):
            issues.append(Issue(txt, n, f"expected 'class cx cy w h' (5 fields) or a polygon, got {len(parts)} fields"))
            continue
        try:
            cid = int(parts[0])
            vals = [float(v) for v in parts[1:]]
        except ValueError:
            issues.append(Issue(txt, n, f"not numbers: '{raw.strip()}'"))
            continue
        if not 0 <= cid < len(names):
            issues.append(Issue(txt, n, f"class id {cid} outside 0..{len(names) - 1}"))
            continue
        if not all(v == v for v in vals):
            issues.append(Issue(txt, n, "NaN coordinate"))
            continue
        if len(vals) == 4:
            cx, cy, w, h = vals
            x1, y1, x2, y2 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
        else:
            xs, ys = vals[0::2], vals[1::2]
            x1, y1, x2, y2 = min(xs), min(ys), max(xs), max(ys)
        tol = 1e-3
        if x1 < -tol or y1 < -tol or x2 > 1 + tol or y2 > 1 + tol:
            issues.append(Issue(txt, n, f"normalised box ({x1:.4g}, {y1:.4g}, {x2:.4g}, {y2:.4g}) is outside 0..1"))
            continue
        if x2 <= x1 or y2 <= y1:
            issues.append(Issue(txt, n, "zero-size box"))
            continue
        x1, y1, x2, y2 = max(x1, 0.0), max(y1, 0.0), min(x2, 1.0), min(y2, 1.0)
        boxes.append(Box(names[cid], x1 * width, y1 * height, x2 * width, y2 * height))
    return boxes


def read_yolo(source: str | Path) -> tuple[Dataset, dict[str, list[Path]]]:
    """Read a YOLO dataset from a ``data.yaml`` or a folder (``images/`` + ``labels/`` + ``classes.txt``
    or ``data.yaml`` inside). Returns the dataset and its split membership (split -> image paths)."""
    src = Path(source)
    issues: list[Issue] = []
    if src.is_dir():
        yml = next((src / n for n in ("data.yaml", "data.yml", "dataset.yaml") if (src / n).is_file()), None)
        if yml is None:
            classes = src / "classes.txt"
            if not classes.is_file():
                raise InputError(f"{src}: a YOLO folder needs data.yaml or classes.txt")
            names = [ln.strip() for ln in classes.read_text().splitlines() if ln.strip()]
            img_dir = src / "images" if (src / "images").is_dir() else src
            splits = {"train": sorted(q for q in img_dir.rglob("*") if q.suffix.lower() in IMAGE_SUFFIXES)}
        else:
            src = yml
    if src.is_file():
        doc = load_data_yaml(src)
        names = doc["names"]
        splits = {}
        for s in SPLITS:
            if doc.get(s):
                splits[s] = _split_images(doc["root"], doc[s])
    elif not src.is_dir():
        raise InputError(f"{src}: no such YOLO dataset (folder or data.yaml)")
    samples: list[Sample] = []
    seen: dict[Path, Sample] = {}
    for images in splits.values():
        for img in images:
            if img in seen:
                continue
            if not img.is_file():
                issues.append(Issue(img, 0, "image listed in the split does not exist"))
                continue
            sample = sized_sample(img, issues)
            if sample is None:
                continue
            txt = label_path(img)
            if txt.is_file():
                sample.boxes = read_label_file(txt, names, sample.width, sample.height, issues)
            seen[img] = sample
            samples.append(sample)
    return Dataset(samples, list(names), issues), splits


def yolo_line(box: Box, cid: int, width: int, height: int) -> str:
    """``class cx cy w h`` normalised, 6 decimals (a 4000-px image keeps sub-pixel precision)."""
    cx, cy = (box.x1 + box.x2) / 2 / width, (box.y1 + box.y2) / 2 / height
    return f"{cid} {cx:.6f} {cy:.6f} {box.w / width:.6f} {box.h / height:.6f}"


def unique_names(samples: Iterable[Sample]) -> list[str]:
    """File names for the flat ``images/`` folder: the source name, ``__2``, ``__3`` ... on collision."""
    used: set[str] = set()
    out: list[str] = []
    for s in samples:
        stem, suf = s.image.stem, s.image.suffix.lower()
        name, k = stem + suf, 2
        while name.lower() in used:
            name, k = f"{stem}__{k}{suf}", k + 1
        used.add(name.lower())
        out.append(name)
    return out


def write_yolo(dataset: Dataset, out: str | Path, assignment: Mapping[str, str] | None = None, *,
               link: bool = False) -> Path:
    """Write ``dataset`` as a YOLO folder; ``assignment`` maps written image name -> split.

    Without an assignment every image goes to ``train``. Returns the ``data.yaml`` path. ``link``
    hard-links images (falls back to a copy across file systems) instead of copying them.
    """
    root = Path(out)
    if root.exists() and any(root.iterdir()):
        raise InputError(f"output folder {root} is not empty: choose a new one")
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "labels").mkdir(parents=True, exist_ok=True)
    ids = {n: i for i, n in enumerate(dataset.classes)}
    lists: dict[str, list[str]] = {s: [] for s in SPLITS}
    for sample, name in zip(dataset.samples, unique_names(dataset.samples)):
        dst = root / "images" / name
        if link:
            try:
                dst.hardlink_to(sample.image)
            except OSError:
                shutil.copy2(sample.image, dst)
        else:
            shutil.copy2(sample.image, dst)
        lines = [yolo_line(b, ids[b.name], sample.width, sample.height) for b in sample.boxes if b.name in ids]
        (root / "labels" / name).with_suffix(".txt").write_text("".join(ln + "\n" for ln in lines))
        split = (assignment or {}).get(name, "train")
        lists[split].append(f"./images/{name}")
    doc: dict[str, Any] = {}
    for s in SPLITS:
        if lists[s]:
            (root / f"{s}.txt").write_text("".join(p + "\n" for p in lists[s]))
            doc[s] = f"{s}.txt"
    doc["nc"] = len(dataset.classes)
    doc["names"] = {i: n for i, n in enumerate(dataset.classes)}
    (root / "data.yaml").write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    return root / "data.yaml"


def resolved_data_yaml(data: str | Path, out: str | Path) -> Path:
    """A copy of ``data`` with an absolute ``path`` (what Ultralytics needs wherever it runs); returns it."""
    doc = load_data_yaml(data)
    raw = yaml.safe_load(Path(data).read_text())
    raw["path"] = str(doc["root"])
    raw["names"] = {i: n for i, n in enumerate(doc["names"])}
    dst = Path(out)
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(yaml.safe_dump(raw, sort_keys=False, allow_unicode=True))
    return dst
