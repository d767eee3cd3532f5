"""KITTI object ``label_2`` reader: ``type trunc occ alpha x1 y1 x2 y2 h w l x y z ry [score]`` per line.

Images are looked up in ``image_2`` beside ``label_2`` (or ``images=``). ``DontCare`` regions are
dropped by default (they are unlabelled areas, not objects).
"""

from __future__ import annotations

from pathlib import Path

from .model import Box, Dataset, Issue, Sample, check_box, find_image, ordered_classes, sized_sample

KITTI_CLASSES = ["Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc"]


def read_kitti(labels: str | Path, images: str | Path | None = None, *, drop: tuple[str, ...] = ("DontCare",)
               ) -> Dataset:
    """Read every ``*.txt`` in ``labels`` (a ``label_2`` folder)."""
    label_dir = Path(labels)
    image_dir = Path(images) if images else label_dir.parent / "image_2"
    samples: list[Sample] = []
    issues: list[Issue] = []
    files = sorted(label_dir.glob("*.txt"))
    if not files:
        issues.append(Issue(label_dir, 0, "no KITTI label .txt file found"))
    for txt in files:
        image = find_image(image_dir, txt.stem)
        if image is None:
            issues.append(Issue(txt, 0, f"image '{txt.stem}' not found in {image_dir}"))
            continue
        sample = sized_sample(image, issues)
        if sample is None:
            continue
        for n, raw in enumerate(txt.read_text(errors="replace").splitlines(), 1):
            parts = raw.split()
            if not parts:
                continue
            if len(parts) not in (15, 16):
                issues.append(Issue(txt, n, f"expected 15 or 16 fields, got {len(parts)}"))
                continue
            if parts[0] in drop:
                continue
            try:
                x1, y1, x2, y2 = (float(v) for v in parts[4:8])
            except ValueError:
                issues.append(Issue(txt, n, f"box fields are not numbers: {' '.join(parts[4:8])}"))
                continue
            box = check_box(Box(parts[0], x1, y1, x2, y2), sample.width, sample.height, txt, n, issues)
            if box is not None:
                sample.boxes.append(box)
        samples.append(sample)
    names = [c for c in KITTI_CLASSES if any(b.name == c for s in samples for b in s.boxes)]
    return Dataset(samples, ordered_classes(samples, names), issues)
