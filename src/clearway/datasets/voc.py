"""Pascal VOC reader: one ``.xml`` per image (``<size>``, ``<object><name>`` + ``<bndbox>``), any folder depth.

VOC pixel corners are used as written (no 1-based shift: most exporters, Roboflow's and LabelImg's
included, write 0-based or clipped pixel values). ``difficult`` objects are kept (``keep_difficult``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from xml.parsers import expat

from .model import Box, Dataset, Issue, Sample, check_box, find_image, image_size, ordered_classes


def _parse_with_lines(path: Path) -> tuple[ET.Element, dict[int, int]]:
    """Parse an XML file, remembering the source line of every element (``id(element) -> line``).

    expat records the line of each start tag in document order; ``Element.iter()`` visits the same
    elements in the same order.
    """
    data = path.read_bytes()
    root = ET.fromstring(data)
    starts: list[int] = []
    p = expat.ParserCreate()
    p.StartElementHandler = lambda *_: starts.append(p.CurrentLineNumber)
    p.Parse(data, True)
    return root, {id(el): line for el, line in zip(root.iter(), starts)}


def _number(el: ET.Element | None, tag: str) -> float | None:
    if el is None:
        return None
    t = el.findtext(tag)
    try:
        return float(t) if t is not None else None
    except ValueError:
        return None


def read_voc(folder: str | Path, *, keep_difficult: bool = True) -> Dataset:
    """Read every ``*.xml`` under ``folder``; the image is ``<filename>`` beside the XML (else same stem)."""
    root_dir = Path(folder)
    samples: list[Sample] = []
    issues: list[Issue] = []
    xmls = sorted(root_dir.rglob("*.xml"))
    if not xmls:
        issues.append(Issue(root_dir, 0, "no Pascal VOC .xml file found"))
    for xml in xmls:
        try:
            root, lines = _parse_with_lines(xml)
        except ET.ParseError as exc:
            issues.append(Issue(xml, exc.position[0], f"not well-formed XML: {exc}"))
            continue
        if root.tag != "annotation":
            issues.append(Issue(xml, 1, f"root element is <{root.tag}>, expected <annotation>"))
            continue
        fname = (root.findtext("filename") or "").strip()
        image = xml.parent / fname if fname and (xml.parent / fname).is_file() else find_image(xml.parent, xml.stem)
        if image is None:
            issues.append(Issue(xml, lines.get(id(root.find("filename")), 0) if root.find("filename") is not None
                                else 0, f"image '{fname or xml.stem}' not found beside the XML"))
            continue
        size = root.find("size")
        w, h = _number(size, "width"), _number(size, "height")
        if not w or not h:
            real = image_size(image)
            if real is None:
                issues.append(Issue(image, 0, "unreadable image"))
                continue
            w, h = real
        sample = Sample(image, int(w), int(h))
        for obj in root.iter("object"):
            line = lines.get(id(obj), 0)
            name = (obj.findtext("name") or "").strip()
            if not name:
                issues.append(Issue(xml, line, "<object> without a <name>"))
                continue
            if not keep_difficult and (obj.findtext("difficult") or "0").strip() == "1":
                continue
            bb = obj.find("bndbox")
            vals = [_number(bb, k) for k in ("xmin", "ymin", "xmax", "ymax")]
            if bb is None or any(v is None for v in vals):
                issues.append(Issue(xml, lines.get(id(bb), line) if bb is not None else line,
                                    f"object '{name}' has no numeric <bndbox> xmin/ymin/xmax/ymax"))
                continue
            box = check_box(Box(name, *vals), sample.width, sample.height, xml,  # type: ignore[arg-type]
                            lines.get(id(bb), line), issues)
            if box is not None:
                sample.boxes.append(box)
        samples.append(sample)
    return Dataset(samples, ordered_classes(samples), issues)
