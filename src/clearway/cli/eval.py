"""``clearway eval``: score grids, navigation decisions, depth, detection and stereo against GT."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click

from ..errors import InputError
from .common import config_options, handle_errors, load_cli_config


def _frames(labels: list[Any], source: str | None, config: Any) -> Iterator[Any]:
    """Frames for grid/navigation runs: a video/folder (``--source``, index = position) or the labels' images."""
    from ..bench.pipeline_bench import _prepare
    from ..types import Frame

    if source is not None:
        import cv2

        path = Path(source)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
            for i, p in enumerate(files):
                img = cv2.imread(str(p))
                if img is None:
                    raise InputError(f"cannot decode {p}")
                yield Frame(_prepare(img, config), index=i, timestamp=i / 30.0, source=str(p))
            return
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise InputError(f"cannot open video {path}")
        fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
        i = 0
        try:
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                yield Frame(_prepare(img, config), index=i, timestamp=i / fps, source=str(path))
                i += 1
        finally:
            cap.release()
        return
    from ..eval.labels import read_image

    if not all(lab.image is not None for lab in labels):
        raise InputError("grid/navigation evaluation needs --predictions, --source, or an 'image' on every label")
    for lab in labels:
        yield Frame(_prepare(read_image(lab.image), config), index=lab.frame, timestamp=lab.frame / 30.0,
                    source=str(lab.image))


@click.command(name="eval")
@click.argument("kind", type=click.Choice(["grid", "navigation", "depth", "detection", "stereo", "scene", "distance",
                                                  "ttc", "guidance"]))
@click.argument("data", type=click.Path())
@click.option("--model", default=None,
              help="model name or path (depth, detection; stereo: detector for per-object distances)")
@click.option("--predictions", type=click.Path(dir_okay=False), default=None,
              help="grid/navigation: JSONL frame records written by 'clearway run' (instead of running the pipeline)")
@click.option("--source", type=click.Path(), default=None,
              help="grid/navigation: video or image folder to run the pipeline on (frame index = position)")
@click.option("--conf", type=click.FloatRange(0, 1), default=0.25, show_default=True,
              help="detection: confidence threshold for precision / recall / F1")
@click.option("--num-disparities", "num_disparities", default=None, metavar="N|auto",
              help="stereo: SGBM disparity range (a multiple of 16, or 'auto' = the dataset's range: Middlebury "
                   "ndisp, else the GT maximum, rounded up to 16); default: the config's stereo.num_disparities")
@click.option("--format", "fmt", type=click.Choice(["auto", "yolo", "coco", "kitti"]), default="auto",
              show_default=True, help="detection: label format (auto prefers a folder's YOLO labels over COCO JSON)")
@click.option("--scaling", type=click.Choice(["median", "none"]), default="median", show_default=True,
              help="depth: median scaling per image (scale-ambiguous models) or score metric output as is")
@click.option("--include-unregistered", is_flag=True,
              help="depth: also score depth that is not registered to the image (the raw NYU frame)")
@click.option("--depth-model", "depth_model", default=None,
              help="distance: also score this depth model's metres alone and combined with the geometry")
@click.option("--boxes", type=click.Choice(["detector", "labels"]), default="detector", show_default=True,
              help="distance: detector boxes matched to the labels (needs --model), or the labels' own boxes")
@click.option("--limit", type=click.IntRange(min=1), default=None, help="evaluate at most this many images/pairs")
@click.option("--report", "report_dir", type=click.Path(file_okay=False), default=None,
              help="write a Markdown report with plots into this folder")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None, help="write the metrics as JSON")
@click.option("--ego", type=click.Choice(["vehicle", "walker"]), default="vehicle", show_default=True,
              help="guidance on KITTI frames: the ego corridor (vehicle |x|<=1.8 m to the stopping distance at "
                   "collision.speed_mps; walker |x|<=0.6 m to 2 m)")
@click.option("--progress/--no-progress", default=True, help="show progress bars")
@config_options
@handle_errors
def command(kind, data, model, predictions, source, conf, fmt, num_disparities, scaling, include_unregistered,
            depth_model, boxes, limit, report_dir, json_out, ego, progress,
            config_path, preset, overrides) -> None:
    """Evaluate KIND (grid, navigation, depth, detection, stereo, scene, distance, ttc, guidance) on the labelled
    DATA (``ttc``: DATA is ``synthetic``, the rendered approach scenarios).

    guidance: DATA is the walk label CSV (with --source VIDEO or --predictions), a folder of highway
    stills, a KITTI object folder (image_2/ + label_2/) or a synthetic scene folder."""
    from ..eval import labels as L
    from ..eval import report as R
    from ..eval import runners

    config = load_cli_config(config_path, preset, overrides)
    if kind in ("grid", "navigation"):
        labels = L.read_navigation_labels(data)
        if predictions is not None:
            results = runners.read_results_jsonl(predictions)
        else:
            results = runners.run_pipeline(config, _frames(labels, source, config), progress)
        fn = runners.eval_grid if kind == "grid" else runners.eval_navigation
        evals = [fn(labels, results, str(data))]
    elif kind == "depth":
        evals = [runners.eval_depth(data, model or config.depth.model or None, limit, progress,
                                    include_unregistered=include_unregistered, scaling=scaling)]
    elif kind == "detection":
        evals = [runners.eval_detection(data, model or config.detector.model, conf, limit=limit, progress=progress,
                                        fmt=fmt)]
    elif kind == "stereo":
        nd = num_disparities
        if nd is not None and nd != "auto":
            if not nd.isdigit() or int(nd) % 16 or int(nd) < 16:
                raise InputError(f"--num-disparities must be 'auto' or a multiple of 16, got {nd!r}")
            nd = int(nd)
        evals = [runners.eval_stereo(data, config.stereo, limit=limit, progress=progress, detector=model,
                                     num_disparities=nd)]
    elif kind == "guidance":
        from ..eval.guidance import run_guidance

        evals = [run_guidance(data, config, source, predictions, progress, ego)]
    elif kind == "ttc":
        from ..eval.ttc import eval_ttc

        evals = [eval_ttc(progress)]
    elif kind == "distance":
        from ..eval.distance import eval_distance

        evals = [eval_distance(data, config, model or config.detector.model, depth_model, boxes, limit, progress)]
    else:
        evals = runners.eval_scene(data, config, progress)
    for r in evals:
        click.echo(R.section(r))
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps([r.to_dict() for r in evals], indent=2, default=str), encoding="utf-8")
    if report_dir:
        from ..bench.pipeline_bench import machine_description

        path = R.write_report(report_dir, evals, title=f"clearway eval {kind}", machine=machine_description())
        click.echo(f"report: {path}")
