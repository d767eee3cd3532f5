"""``clearway batch run|eval``: many recordings, streams or datasets, on Ray (local or a cluster) or serially."""

from __future__ import annotations

import sys
from typing import Any

import click

from ..eval.dispatch import KINDS
from .common import config_options, handle_errors, load_cli_config


def _where(fn: Any) -> Any:
    """The options both subcommands share: where and how the batch runs."""
    for decorator in reversed([
        click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
                     help="output folder: one subfolder per input, plus the merged report"),
        click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
                     help="Ray actors sharing the files (each live source gets one more of its own)"),
        click.option("--cpus-per-worker", type=click.FloatRange(min=0, min_open=True), default=1.0,
                     show_default=True, help="CPUs Ray reserves for each worker"),
        click.option("--address", default=None, metavar="auto|ray://HOST:PORT",
                     help="join this Ray cluster; default: start a local Ray for this batch and stop it after"),
        click.option("--retries", type=click.IntRange(min=0), default=1, show_default=True,
                     help="more attempts for an input whose attempt raised or whose worker died"),
        click.option("--serial", is_flag=True, help="no Ray: one worker in this process (same results)"),
        click.option("--progress/--no-progress", default=True, help="progress bar over inputs and frames"),
    ]):
        fn = decorator(fn)
    return fn


def _options(workers: int, cpus_per_worker: float, address: str | None, retries: int, serial: bool,
             progress: bool) -> Any:
    from ..batch.scheduler import BatchOptions

    return BatchOptions(workers=workers, cpus_per_worker=cpus_per_worker, address=address, retries=retries,
                        serial=serial, progress=progress)


def _finish(outcomes: list[Any], report: Any) -> None:
    from ..batch.report import run_table

    click.echo(run_table(outcomes))
    click.echo(f"report: {report}")
    if any(o.status == "cancelled" for o in outcomes):
        sys.exit(130)
    if any(o.status == "failed" for o in outcomes):
        sys.exit(1)


@click.group(name="batch")
def command() -> None:
    """Run or evaluate many inputs at once, one task per input, on Ray (extra 'ray') or serially."""


@command.command(name="run")
@click.argument("inputs", nargs=-1, required=True)
@_where
@click.option("--video/--no-video", default=True, show_default=True, help="write OUT/<input>/video.mp4")
@click.option("--jsonl/--no-jsonl", default=True, show_default=True, help="write OUT/<input>/frames.jsonl")
@click.option("--max-frames", type=click.IntRange(min=1), default=None,
              help="stop each input after N frames (live sources otherwise run until Ctrl-C)")
@config_options
@handle_errors
def run_command(inputs: tuple[str, ...], out_dir: str, workers: int, cpus_per_worker: float, address: str | None,
                retries: int, serial: bool, progress: bool, video: bool, jsonl: bool, max_frames: int | None,
                config_path: str | None, preset: str | None, overrides: tuple[str, ...]) -> None:
    """Run the pipeline on every INPUT (video, image folder, stream URL, camera): per input
    OUT/<name>/{video.mp4,frames.jsonl,summary.json}, merged into OUT/report.md and OUT/report.json."""
    from ..batch import plan_inputs
    from ..batch.report import write_run_report
    from ..batch.scheduler import WorkerSpec, run_batch
    from ..bench.pipeline_bench import machine_description

    config = load_cli_config(config_path, preset or (None if config_path else "desktop"), overrides)
    items = plan_inputs(list(inputs))
    spec = WorkerSpec("run", config, {"video": video, "jsonl": jsonl, "max_frames": max_frames})
    outcomes = run_batch(items, out_dir, spec, _options(workers, cpus_per_worker, address, retries, serial, progress))
    _finish(outcomes, write_run_report(out_dir, outcomes, machine=machine_description()))


@command.command(name="eval")
@click.argument("kind", type=click.Choice(KINDS))
@click.argument("datasets", nargs=-1, required=True)
@_where
@click.option("--model", default=None, help="model name or path, as for 'clearway eval'")
@click.option("--limit", type=click.IntRange(min=1), default=None, help="at most this many images/pairs per dataset")
@click.option("--num-disparities", "num_disparities", default=None, metavar="N|auto", help="stereo: as 'clearway eval'")
@config_options
@handle_errors
def eval_command(kind: str, datasets: tuple[str, ...], out_dir: str, workers: int, cpus_per_worker: float,
                 address: str | None, retries: int, serial: bool, progress: bool, model: str | None,
                 limit: int | None, num_disparities: str | None, config_path: str | None, preset: str | None,
                 overrides: tuple[str, ...]) -> None:
    """Score KIND on every dataset in DATASETS, one task each; the merged report in OUT/ is the one
    'clearway eval KIND' writes for those datasets' results, in the order given."""
    from ..batch import plan_inputs
    from ..batch.report import write_eval_report
    from ..batch.scheduler import WorkerSpec, run_batch
    from ..bench.pipeline_bench import machine_description

    config = load_cli_config(config_path, preset, overrides)
    items = plan_inputs(list(datasets), datasets=True)
    opts: dict[str, Any] = {"eval_kind": kind, "model": model, "limit": limit}
    if num_disparities is not None:
        opts["num_disparities"] = num_disparities
    spec = WorkerSpec("eval", config, opts)
    outcomes = run_batch(items, out_dir, spec, _options(workers, cpus_per_worker, address, retries, serial, progress))
    _finish(outcomes, write_eval_report(out_dir, outcomes, kind=kind, machine=machine_description()))


@command.command(name="bench")
@click.argument("inputs", nargs=-1, required=True)
@click.option("--workers", "workers", default="1,2", show_default=True, help="Ray worker counts, comma-separated")
@click.option("--cpus-per-worker", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True)
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True, help="timed batches per row")
@click.option("--max-frames", type=click.IntRange(min=1), default=None, help="frames per input")
@click.option("--markdown", "markdown", type=click.Path(dir_okay=False), default=None, help="also write the table here")
@config_options
@handle_errors
def bench_command(inputs: tuple[str, ...], workers: str, cpus_per_worker: float, repeat: int, max_frames: int | None,
                  markdown: str | None, config_path: str | None, preset: str | None,
                  overrides: tuple[str, ...]) -> None:
    """Throughput of the serial loop and of Ray with each worker count, on INPUTS, in one run."""
    from pathlib import Path

    from ..batch import plan_inputs
    from ..batch.bench import bench_batch, to_markdown
    from ..errors import InputError

    try:
        counts = tuple(int(w) for w in workers.split(","))
    except ValueError:
        raise InputError(f"--workers must be comma-separated integers, got {workers!r}") from None
    config = load_cli_config(config_path, preset or (None if config_path else "desktop"), overrides)
    items = plan_inputs(list(inputs))
    rows, ray_start_s = bench_batch(items, config, workers=counts, repeat=repeat, max_frames=max_frames,
                                    cpus_per_worker=cpus_per_worker)
    table = to_markdown(rows, ray_start_s, len(items))
    click.echo(table)
    if markdown:
        Path(markdown).write_text(table + "\n", encoding="utf-8")
