"""``load_detector``: a model (registry name or path) -> the right :class:`Detector`.

Family recognition from the tensor signature (``family="auto"``), first match wins:

1. ``.pt`` file -> ``ultralytics`` backend.
2. four outputs, one ``[1, K, 4]`` and one ``[1]`` -> ``ssd`` (TFLite detection post-process).
3. one 4-D output ``[1, h, w, C]`` (NHWC) with ``input / h == 8`` and small ``C`` -> ``fomo``.
4. one 4-D output ``[1, 5 + nc, gh, gw]`` (NCHW) with ``input / gh == 16`` -> ``fastestdet``.
5. one 3-D output: Ultralytics metadata, a ``[1, 4 + nc, N]`` (channels-first) head or a
   ``[1, K, 6]`` NMS head -> ``yolo``; ``[1, N, 85]`` with ``N`` = anchors of strides 8/16/32
   and no Ultralytics metadata -> ``yolox``; other ``[1, N, C]`` -> ``yolo``.

Anything else is a :class:`ModelError` listing the inputs and outputs found.
Labels: ``labels=`` option, else the registry entry's map (shipped or beside the model), else
names embedded in the model (Ultralytics, ``clearway export`` ONNX), else ``<model stem>_labels.txt``
beside the model (``clearway export`` TFLite), else the family default (``coco80`` / ``coco91_ssd``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..config import DetectorConfig, field_default
from ..errors import ClearwayError, ModelError
from ..models.cache import resolve_model
from ..models.labels import embedded_metadata, embedded_names, load_labels, read_labels, shipped_labels
from ..models.registry import REGISTRY, ModelEntry, find_entry_by_filename
from ..runtime import Session, open_session
from .base import Detector, DetectorOptions, input_layout
from .yolox import anchors_count

FAMILIES = ("yolo", "ssd", "fomo", "fastestdet", "yolox", "ultralytics")


def _signature(session: Session) -> str:
    return "inputs: " + "; ".join(s.describe() for s in session.inputs) + " | outputs: " + \
        "; ".join(s.describe() for s in session.outputs)


def recognise(session: Session, metadata: Mapping[str, str] | None = None) -> str:
    """The detector family of a loaded model, from its tensors (see the module docstring)."""
    ins, outs = session.inputs, session.outputs
    meta = metadata or {}
    if len(ins) == 1 and len(ins[0].shape) == 4:
        _, ih, iw = input_layout(ins[0])
        if len(outs) == 4:
            shapes = [s.shape for s in outs]
            if any(len(s) == 3 and s[-1] == 4 for s in shapes) and any(len(s) == 1 for s in shapes):
                return "ssd"
        if len(outs) == 1:
            o = outs[0].shape
            if len(o) == 4 and ih and o[1] > 0 and ih // o[1] == 8 and 1 < o[3] <= 64 and o[1] == o[2]:
                return "fomo"
            if len(o) == 4 and ih and o[2] > 0 and ih // o[2] == 16 and o[1] > 5:
                return "fastestdet"
            if len(o) == 3:
                if "names" in meta or str(meta.get("author", "")).lower() == "ultralytics":
                    return "yolo"
                a, b = o[1], o[2]
                if b == 85 and ih and iw and a == anchors_count(ih, iw):
                    return "yolox"
                if b > 5 and ih and iw and a == 3 * anchors_count(ih, iw):
                    raise ModelError(f"{session.path.name} looks like an anchor-based YOLOv5/v7 head with objectness "
                                     f"({_signature(session)}); it is not supported: export the anchor-free "
                                     "YOLOv5u / YOLOv8 / YOLO11 instead")
                if (a > 4 and (b < 0 or a < b)) or b == 6 or b > 4:
                    return "yolo"
    raise ModelError(f"{session.path.name}: unknown detector signature ({_signature(session)}); "
                     f"set detector.family to one of {', '.join(FAMILIES)} if it is one of them")


def _labels_for(path: Path, entry: ModelEntry | None, family: str, labels: Any,
                meta: Mapping[str, str]) -> dict[int, str]:
    offset = 1 if family == "ssd" else 0
    lines: list[str] | None = None
    if isinstance(labels, Mapping):
        return {int(k): str(v) for k, v in labels.items()}
    if isinstance(labels, (list, tuple)):
        lines = [str(x) for x in labels]
    elif labels:
        lines = load_labels(labels)
    if lines is None and entry is not None and entry.labels:
        beside = path.with_name(entry.labels)
        if beside.is_file():
            lines = read_labels(beside)
        elif entry.labels in ("coco80", "coco91_ssd"):
            lines = shipped_labels(entry.labels)
        elif entry.label_names:
            lines = list(entry.label_names)
    if lines is None:
        names = embedded_names(path, dict(meta))
        if names:
            return names
        beside = path.with_name(f"{path.stem}_labels.txt")  # `clearway export` TFLite / shared FOMO convention
        if beside.is_file():
            lines = read_labels(beside)
    if lines is None:
        if family == "ssd":
            lines = shipped_labels("coco91_ssd")
        elif family in ("yolo", "yolox", "fastestdet"):
            lines = shipped_labels("coco80")
        else:
            lines = []
    return {i - offset: n for i, n in enumerate(lines) if i >= offset}


def load_detector(model: str | Path, family: str = field_default(DetectorConfig, "family"), labels: Any = None, *,
                  threads: int | None = None,
                  providers: list[str] | None = None, delegate: str | None = None,
                  delegate_options: Mapping[str, str] | None = None, **options: Any) -> Detector:
    """Load a detector.

    Args:
        model: registry name or path of a ``.onnx``, ``.tflite`` or ``.pt`` file.
        family: ``"auto"`` (recognise from the tensors) or one of :data:`FAMILIES`.
        labels: label file path, shipped map name, list of names or ``{id: name}``.
        threads, providers, delegate, delegate_options: runtime settings
            (see :func:`clearway.runtime.open_session`).
        **options: :class:`~clearway.detect.base.DetectorOptions` fields (``conf``, ``iou``,
            ``max_det``, ``classes``, ``class_map``, ``dilate``, ``grayscale``, ``input_size``, ...).
    """
    path = resolve_model(model)
    entry = REGISTRY.get(str(model)) or find_entry_by_filename(path.name)
    opts = DetectorOptions(**options)
    if family not in ("auto", *FAMILIES):
        raise ModelError(f"unknown detector family '{family}' (expected auto or one of {', '.join(FAMILIES)})")
    if path.suffix.lower() == ".pt" or family == "ultralytics":
        from .ultralytics_backend import UltralyticsDetector

        return UltralyticsDetector(path, opts, labels=labels)
    session = open_session(path, threads=threads, providers=providers, delegate=delegate,
                           delegate_options=delegate_options)
    meta = getattr(session, "metadata", None) or embedded_metadata(path)
    fam = recognise(session, meta) if family == "auto" else family
    names = _labels_for(path, entry, fam, labels, meta)
    if fam == "yolo":
        from .yolo import YoloDetector as cls
    elif fam == "ssd":
        from .ssd import SSDDetector as cls
    elif fam == "fomo":
        from .fomo import FomoDetector as cls
    elif fam == "fastestdet":
        from .fastestdet import FastestDetDetector as cls
    else:
        from .yolox import YoloxDetector as cls
    try:
        return cls(session, names, opts)
    except ClearwayError:
        raise
    except (IndexError, ValueError, TypeError) as exc:
        raise ModelError(f"{path.name} does not fit the '{fam}' family: {exc} ({_signature(session)})") from None
