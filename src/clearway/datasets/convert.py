"""Any supported annotation format -> one YOLO dataset (class remapping / merging, grouped split).

Formats: ``coco`` (instances JSON), ``voc`` (folder of XML), ``kitti`` (``label_2`` folder), ``udacity``
(CSV of seed 002) and ``yolo`` (folder or ``data.yaml``). ``auto`` picks by what the source is.
Remapping: ``{"old": "new"}`` renames (several old names to one new name merge them) and
``{"old": None}`` drops a class; ``classes`` fixes the output class list and order (anything else is
dropped and counted).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from .coco import read_coco
from .kitti import read_kitti
from .model import Box, Dataset, Issue, Sample, ordered_classes
from .split import grouped_split
from .udacity import read_udacity_csv
from .voc import read_voc
from .yolo import read_yolo, unique_names, write_yolo

FORMATS = ("auto", "coco", "voc", "kitti", "udacity", "yolo")


def detect_format(source: Path) -> str:
    """Guess the annotation format of ``source`` (a file or folder)."""
    if source.is_file():
        if source.suffix.lower() == ".json":
            return "coco"
        if source.suffix.lower() == ".csv":
            return "udacity"
        if source.suffix.lower() in (".yaml", ".yml"):
            return "yolo"
    elif source.is_dir():
        if any((source / n).is_file() for n in ("data.yaml", "data.yml", "dataset.yaml", "classes.txt")):
            return "yolo"
        if source.name == "label_2" or (source / "label_2").is_dir():
            return "kitti"
        if next(source.rglob("*.xml"), None) is not None:
            return "voc"
    raise InputError(f"cannot tell the annotation format of {source}: pass --format "
                     f"({', '.join(FORMATS[1:])})")


def read_any(source: str | Path, fmt: str = "auto", images: str | Path | None = None) -> Dataset:
    """Read ``source`` in format ``fmt`` (see :data:`FORMATS`)."""
    src = Path(source)
    if not src.exists():
        raise InputError(f"{src}: no such file or folder")
    fmt = detect_format(src) if fmt == "auto" else fmt
    if fmt == "coco":
        return read_coco(src, images)
    if fmt == "voc":
        return read_voc(src)
    if fmt == "kitti":
        return read_kitti(src / "label_2" if (src / "label_2").is_dir() else src, images)
    if fmt == "udacity":
        return read_udacity_csv(src, images)
    if fmt == "yolo":
        return read_yolo(src)[0]
    raise InputError(f"unknown format '{fmt}' (expected one of {', '.join(FORMATS)})")


def parse_mapping(items: Sequence[str]) -> dict[str, str | None]:
    """``["Car=vehicle", "Van=vehicle", "DontCare="]`` -> ``{"Car": "vehicle", "Van": "vehicle", "DontCare": None}``."""
    out: dict[str, str | None] = {}
    for it in items:
        if "=" not in it:
            raise InputError(f"class mapping '{it}' must be OLD=NEW (or OLD= to drop the class)")
        old, new = (s.strip() for s in it.split("=", 1))
        if not old:
            raise InputError(f"class mapping '{it}' has no old class name")
        out[old] = new or None
    return out


@dataclass
class RemapReport:
    renamed: dict[str, str] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)


def remap(dataset: Dataset, mapping: Mapping[str, str | None] | None = None,
          classes: Sequence[str] | None = None) -> tuple[Dataset, RemapReport]:
    """Apply renames/merges/drops, then keep only ``classes`` (in that order) when given."""
    mapping = dict(mapping or {})
    unknown = [k for k in mapping if k not in dataset.classes]
    if unknown:
        raise InputError(f"class mapping names unknown classes {unknown}; the source has {dataset.classes}")
    report = RemapReport({k: v for k, v in mapping.items() if v})
    keep = list(classes) if classes else None
    samples: list[Sample] = []
    for s in dataset.samples:
        boxes: list[Box] = []
        for b in s.boxes:
            name = mapping.get(b.name, b.name) if b.name in mapping else b.name
            if name is None or (keep is not None and name not in keep):
                report.dropped[b.name] = report.dropped.get(b.name, 0) + 1
                continue
            boxes.append(b if name == b.name else Box(name, b.x1, b.y1, b.x2, b.y2))
        samples.append(Sample(s.image, s.width, s.height, boxes))
    base = [mapping.get(c, c) if c in mapping else c for c in dataset.classes]
    declared = keep if keep is not None else [c for i, c in enumerate(base) if c and c not in base[:i]]
    return Dataset(samples, ordered_classes(samples, declared) if keep is None else list(keep),
                   list(dataset.issues)), report


def convert(source: str | Path, out: str | Path, fmt: str = "auto", *, images: str | Path | None = None,
            mapping: Mapping[str, str | None] | None = None, classes: Sequence[str] | None = None,
            ratios: tuple[float, float, float] | None = (0.8, 0.1, 0.1), seed: int = 0, block: int = 1,
            link: bool = False, strict: bool = False) -> tuple[Path, Dataset, RemapReport, dict[str, str]]:
    """Read, remap, split (``ratios=None``: everything in train) and write; returns (data.yaml, dataset, report,
    name -> split). ``strict`` refuses to write anything when the source has any issue."""
    ds = read_any(source, fmt, images)
    if strict and ds.issues:
        raise InputError(f"{len(ds.issues)} problem(s) in {source}, first: {ds.issues[0]}")
    if not ds.samples:
        first = f": {ds.issues[0]}" if ds.issues else ""
        raise InputError(f"no usable image in {source}{first}")
    ds, report = remap(ds, mapping, classes)
    names = unique_names(ds.samples)
    splits = grouped_split([n.rsplit(".", 1)[0] for n in names], ratios, seed, block) if ratios else \
        ["train"] * len(names)
    assignment = dict(zip(names, splits))
    yaml_path = write_yolo(ds, out, assignment, link=link)
    return yaml_path, ds, report, assignment


__all__ = ["FORMATS", "Issue", "RemapReport", "convert", "detect_format", "parse_mapping", "read_any", "remap"]
