"""The in-memory labelled dataset every converter produces and every writer consumes.

Boxes are in **source pixels**, ``(x1, y1, x2, y2)`` with the origin at the top-left corner of the image
and x to the right; a class is a *name* (the YOLO writer turns names into ids). Problems found while
reading are collected as :class:`Issue` (file, line, message) instead of stopping at the first one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..io.decode import IMAGE_SUFFIXES


@dataclass(frozen=True)
class Box:
    """One labelled box: class name and corners in source pixels (x1 < x2, y1 < y2)."""

    name: str
    x1: float
    y1: float
    x2: float
    y2: float

    @property
    def w(self) -> float:
        return self.x2 - self.x1

    @property
    def h(self) -> float:
        return self.y2 - self.y1


@dataclass
class Sample:
    """One image and its boxes. ``width``/``height`` in pixels (0 when not known yet)."""

    image: Path
    width: int = 0
    height: int = 0
    boxes: list[Box] = field(default_factory=list)


@dataclass(frozen=True)
class Issue:
    """A broken file or label: where (file, 1-based line or 0 for the whole file) and what."""

    file: Path
    line: int
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else str(self.file)
        return f"{where}: {self.message}"


@dataclass
class Dataset:
    """Samples plus the class names in id order and every issue met while reading."""

    samples: list[Sample]
    classes: list[str]
    issues: list[Issue] = field(default_factory=list)


def ordered_classes(samples: list[Sample], declared: list[str] | None = None) -> list[str]:
    """Declared class names first (their order), then any other name in order of first appearance."""
    names = list(declared or [])
    for s in samples:
        for b in s.boxes:
            if b.name not in names:
                names.append(b.name)
    return names


def check_box(box: Box, width: int, height: int, file: Path, line: int, issues: list[Issue],
              tolerance: float = 1.0) -> Box | None:
    """Validate a pixel box against the image size: clip up to ``tolerance`` px outside, else an issue.

    Returns the (clipped) box, or ``None`` with an :class:`Issue` appended when it is empty, inverted,
    not finite or further than ``tolerance`` pixels outside the image.
    """
    vals = (box.x1, box.y1, box.x2, box.y2)
    if not all(v == v and abs(v) != float("inf") for v in vals):
        issues.append(Issue(file, line, f"box of '{box.name}' has a non-finite coordinate {vals}"))
        return None
    if box.x2 <= box.x1 or box.y2 <= box.y1:
        issues.append(Issue(file, line, f"box of '{box.name}' is empty or inverted {vals}"))
        return None
    if width > 0 and height > 0:
        if (box.x1 < -tolerance or box.y1 < -tolerance or box.x2 > width + tolerance
                or box.y2 > height + tolerance):
            issues.append(Issue(file, line, f"box of '{box.name}' {vals} lies outside the {width}x{height} image"))
            return None
        x1, y1 = max(0.0, box.x1), max(0.0, box.y1)
        x2, y2 = min(float(width), box.x2), min(float(height), box.y2)
        if x2 <= x1 or y2 <= y1:
            issues.append(Issue(file, line, f"box of '{box.name}' is empty after clipping to the image"))
            return None
        return Box(box.name, x1, y1, x2, y2)
    return box


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of an image file read from its header only (OpenCV fallback), or None if unreadable."""
    try:
        from PIL import Image  # optional: reads the header only

        with Image.open(path) as im:
            return int(im.width), int(im.height)
    except ImportError:
        pass
    except Exception:  # any decoder error means unreadable
        return None
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    return int(img.shape[1]), int(img.shape[0])


def sized_sample(image: Path, issues: list[Issue]) -> Sample | None:
    """A :class:`Sample` of ``image`` with its size read from the file, or ``None`` (and an issue) if unreadable."""
    size = image_size(image)
    if size is None:
        issues.append(Issue(image, 0, "unreadable image"))
        return None
    return Sample(image, *size)


def find_image(folder: Path, stem: str) -> Path | None:
    """The image called ``stem`` with any known suffix in ``folder`` (None if there is none)."""
    for suf in IMAGE_SUFFIXES:
        for cand in (folder / (stem + suf), folder / (stem + suf.upper())):
            if cand.is_file():
                return cand
    return None
