"""One entry point for every evaluation kind: ``evaluate(kind, data, config, ...) -> [EvalResult]``.

``clearway eval`` and ``clearway batch eval`` both call :func:`evaluate`, so a dataset scored on its own
and the same dataset scored inside a batch give the same results.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError
from . import runners
from .runners import EvalResult

KINDS = ("grid", "navigation", "depth", "detection", "stereo", "scene", "distance", "ttc", "guidance")


def label_frames(labels: list[Any], source: str | None, config: Any) -> Iterator[Any]:
    """Frames for grid/navigation runs: a video/folder (``source``, read by ``clearway.io.open_source`` with
    every frame kept: index = position) or the labels' images."""
    from ..io.sources import open_source, prepare_image
    from ..types import Frame

    if source is not None:
        with open_source(source, config.source.model_copy(update={"skip": 1})) as src:
            yield from src.frames()
        return
    from .labels import read_image

    check_frames_input(labels, source)
    for lab in labels:
        image = prepare_image(read_image(lab.image), config.source.target_width, config.source.grayscale)
        yield Frame(image, index=lab.frame, timestamp=lab.frame / 30.0, source=str(lab.image))


def check_frames_input(labels: list[Any], source: str | None) -> None:
    """The labels' images are needed when no ``source`` is given (InputError otherwise)."""
    if source is None and not all(lab.image is not None for lab in labels):
        raise InputError("grid/navigation evaluation needs --predictions, --source, or an 'image' on every label")


def parse_num_disparities(value: str | int | None) -> int | str | None:
    """``None``, ``"auto"`` or a positive multiple of 16 (InputError otherwise)."""
    if value is None or value == "auto":
        return value
    text = str(value)
    if not text.isdigit() or int(text) % 16 or int(text) < 16:
        raise InputError(f"--num-disparities must be 'auto' or a multiple of 16, got {value!r}")
    return int(text)


def evaluate(kind: str, data: str | Path, config: Any, *, model: str | None = None, predictions: str | None = None,
             source: str | None = None, conf: float = 0.25, fmt: str = "auto",
             num_disparities: str | int | None = None, scaling: str = "median", include_unregistered: bool = False,
             depth_model: str | None = None, boxes: str = "detector", baseline: bool = False,
             ego: str = "vehicle", limit: int | None = None,
             progress: bool = True) -> list[EvalResult]:
    """Score ``kind`` on the labelled ``data`` with ``config``; the options are those of ``clearway eval``
    (``ttc``: ``data`` is ``synthetic``, the rendered approach scenarios)."""
    from . import labels as L

    if kind not in KINDS:
        raise InputError(f"unknown evaluation kind {kind!r}; choose one of {', '.join(KINDS)}")
    data = str(data)
    if kind in ("grid", "navigation"):
        nav = L.read_navigation_labels(data)
        if predictions is not None:
            results = runners.read_results_jsonl(predictions)
        else:
            check_frames_input(nav, source)  # before the pipeline is built (a missing input is the first error)
            results = runners.run_pipeline(config, label_frames(nav, source, config), progress)
        fn = runners.eval_grid if kind == "grid" else runners.eval_navigation
        return [fn(nav, results, data)]
    if kind == "depth":
        return [runners.eval_depth(data, model or config.depth.model or None, limit, progress,
                                   include_unregistered=include_unregistered, scaling=scaling)]
    if kind == "detection":
        return [runners.eval_detection(data, model or config.detector.model, conf, limit=limit, progress=progress,
                                       fmt=fmt)]
    if kind == "stereo":
        return [runners.eval_stereo(data, config.stereo, limit=limit, progress=progress, detector=model,
                                    num_disparities=parse_num_disparities(num_disparities), baseline=baseline)]
    if kind == "guidance":
        from .guidance import run_guidance

        return [run_guidance(data, config, source, predictions, progress, ego)]
    if kind == "ttc":
        from .ttc import eval_ttc

        return [eval_ttc(progress)]
    if kind == "distance":
        from .distance import eval_distance

        return [eval_distance(data, config, model or config.detector.model, depth_model, boxes, limit, progress)]
    return runners.eval_scene(data, config, progress)
