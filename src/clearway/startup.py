"""Start-up refusals: a pipeline that cannot see obstacles is an error before the first frame.

Two rules, checked by :func:`clearway.assembly.build_stages` once every stage is built:

* a pipeline that makes decisions (``reasoning.enabled``) with **no perception stage** is a
  :class:`~clearway.errors.ConfigError` that says what to add (not a per-frame "perception lost");
* a pipeline whose only perception is a **detector none of whose classes is an obstacle**
  (e.g. the face-only FOMO model) is refused unless ``pipeline.allow_blind = true``: it would
  say "Path clear." in front of every wall, pole, car and person it is not trained on. Monocular
  depth and stereo see every surface, so with either of them a detector of any classes is fine.

An obstacle class is one whose name (case-insensitive, ``_``/``-`` read as spaces) is in
:data:`OBSTACLE_CLASSES` or contains one of :data:`OBSTACLE_WORDS`: people, vehicles, animals,
street furniture, furniture, structures (COCO-80, KITTI, VOC and generic names).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .errors import ConfigError

OBSTACLE_CLASSES = frozenset({
    # COCO-80 (Ultralytics spelling) minus small hand-held things that do not block a path
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "suitcase", "chair", "couch", "potted plant", "bed",
    "dining table", "toilet", "tv", "refrigerator", "oven", "sink",
    # COCO-91 / VOC spellings
    "motorbike", "aeroplane", "sofa", "pottedplant", "diningtable", "tvmonitor", "trafficlight",
    # KITTI / driving sets
    "pedestrian", "person sitting", "cyclist", "van", "tram", "misc", "rider", "vehicle",
})
OBSTACLE_WORDS = ("obstacle", "stair", "step", "wall", "pole", "post", "door", "barrier", "cone", "curb", "kerb",
                  "bollard", "hole", "drop", "tree", "sign", "bin", "fence", "gate", "pillar", "column", "box",
                  "crate", "vehicle", "person", "pedestrian")


def is_obstacle_class(name: str) -> bool:
    """True when a detector class name names something that blocks a path (see module docstring)."""
    n = str(name).strip().lower().replace("_", " ").replace("-", " ")
    return n in OBSTACLE_CLASSES or any(w in n for w in OBSTACLE_WORDS)


def detector_classes(detector: Any) -> list[str]:
    """The class names a loaded :class:`~clearway.detect.base.Detector` can report (after ``classes``/``class_map``)."""
    model_names: Mapping[int, str] = getattr(detector, "model_names", None) or getattr(detector, "names", {})
    allowed = getattr(detector, "_allowed", None)
    ids = model_names if allowed is None else [k for k in model_names if k in allowed]
    class_map = getattr(getattr(detector, "options", None), "class_map", None) or {}
    return [class_map.get(model_names[k], model_names[k]) for k in ids if model_names[k].lower() != "background"]


def _describe(names: Sequence[str], k: int = 6) -> str:
    shown = ", ".join(repr(n) for n in list(names)[:k])
    return shown + (f", ... ({len(names)} classes)" if len(names) > k else "")


def check_perception(perception: Iterable[Any], config: Any) -> None:
    """Raise :class:`ConfigError` for a pipeline that cannot see obstacles (see module docstring)."""
    stages = list(perception)
    reasoning = getattr(config, "reasoning", None)
    if not stages:
        if reasoning is not None and reasoning.enabled:
            raise ConfigError(
                "the pipeline has no perception stage, so it cannot see obstacles: add one, e.g. a preset "
                "(--preset desktop), a detector (--model clearway-yolov8n-int8-tflite or detector.enabled = true "
                "with detector.model), monocular depth (depth.enabled = true with depth.model) or stereo "
                "(--right RIGHT --calibration FILE)")
        return
    if getattr(getattr(config, "pipeline", None), "allow_blind", False):
        return
    names = [getattr(s, "name", "") for s in stages]
    if any(n in ("depth", "stereo") for n in names):
        return  # dense depth sees every surface
    detectors = [s for s in stages if getattr(s, "name", "") == "detector" and hasattr(s, "detector")]
    if not detectors or len(detectors) != len(stages):
        return  # a user perception stage: its author knows what it sees
    classes = [c for d in detectors for c in detector_classes(d.detector)]
    if classes and not any(is_obstacle_class(c) for c in classes):
        model = getattr(getattr(config, "detector", None), "model", None) or "the detector"
        raise ConfigError(
            f"{model} cannot see obstacles: its classes are {_describe(classes)}, none of them a person, vehicle, "
            "animal, furniture or structure, so guidance would say 'Path clear.' in front of anything else. Use a "
            "detector of obstacle classes (e.g. --model clearway-yolov8n-int8-tflite), add depth.enabled or "
            "stereo, or set pipeline.allow_blind = true to run it anyway")
