"""``clearway eval``: score grids, navigation decisions, depth, detection and stereo against GT."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import InputError
from ..eval.dispatch import KINDS
from .common import config_options, handle_errors, load_cli_config


@click.command(name="eval")
@click.argument("kind", type=click.Choice([*KINDS, "faults"]))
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
                   "ndisp, else the GT maximum, rounded up to 16); default: the config's stereo.num_disparities "
                   "(auto: the calibration's ndisp or f*B/stereo.min_distance_m)")
@click.option("--baseline", is_flag=True,
              help="stereo: also score the plain OpenCV SGBM reference (3-way, grey) in the same run")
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
def command(kind, data, model, predictions, source, conf, baseline, fmt, num_disparities, scaling, include_unregistered,
            depth_model, boxes, limit, report_dir, json_out, ego, progress, config_path, preset, overrides) -> None:
    """Evaluate KIND on the labelled DATA (``ttc``: DATA is ``synthetic``, the rendered approach scenarios).

    guidance: DATA is the walk label CSV (with --source VIDEO or --predictions), a folder of highway
    stills, a KITTI object folder (image_2/ + label_2/) or a synthetic scene folder.

    ``faults`` runs every fault probe of docs/reliability.md on the shared data folder DATA
    (e.g. ../shared/data; models from CLEARWAY_MODEL_PATH or DATA/../models) and prints the table
    fault / expected / observed / verdict; the exit code is 1 when a probe fails."""
    if kind == "faults":
        _faults(data, limit, json_out, progress)
        return
    from ..eval import report as R
    from ..eval.dispatch import evaluate

    config = load_cli_config(config_path, preset, overrides)
    evals = evaluate(kind, data, config, model=model, predictions=predictions, source=source, conf=conf, fmt=fmt,
                     num_disparities=num_disparities, scaling=scaling, include_unregistered=include_unregistered,
                     depth_model=depth_model, boxes=boxes, baseline=baseline, ego=ego, limit=limit,
                     progress=progress)
    for r in evals:
        click.echo(R.section(r))
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps([r.to_dict() for r in evals], indent=2, default=str), encoding="utf-8")
    if report_dir:
        from ..bench.pipeline_bench import machine_description

        path = R.write_report(report_dir, evals, title=f"clearway eval {kind}", machine=machine_description())
        click.echo(f"report: {path}")


def _faults(data: str, limit: int | None, json_out: str | None, progress: bool) -> None:
    import os
    import sys

    from ..eval.faults import run_faults, table

    models = os.environ.get("CLEARWAY_MODEL_PATH", "").split(os.pathsep)[0] or None
    if not Path(data, "video").is_dir():
        raise InputError(f"{data}: not the shared data folder (no video/ inside); pass e.g. ../shared/data")
    rows = run_faults(data, models, frames=limit or 30, progress=progress)
    click.echo(table(rows))
    failed = [r for r in rows if r.verdict == "FAIL"]
    click.echo(f"\n{sum(r.verdict == 'pass' for r in rows)} pass, {len(failed)} FAIL, "
               f"{sum(r.verdict == 'skip' for r in rows)} not probed here")
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps([r.to_dict() for r in rows], indent=2), encoding="utf-8")
    if failed:
        sys.exit(1)

