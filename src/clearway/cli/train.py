"""``clearway train``: YOLO through Ultralytics (``yolo``) or the open FOMO-style centroid model (``fomo``)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import handle_errors


@click.group(name="train", help="Train detectors on a YOLO dataset (needs the training venv: make train-env).")
def command() -> None:
    pass


@command.command(name="yolo", help="Ultralytics YOLO from a model YAML (from scratch) or a local .pt; never downloads.")
@click.option("--data", type=click.Path(exists=True), required=True, help="data.yaml (clearway data convert)")
@click.option("--model", default="yolov8n.yaml", show_default=True, help="model YAML or local .pt")
@click.option("--epochs", type=int, default=30, show_default=True)
@click.option("--imgsz", type=int, default=320, show_default=True, help="square training size, multiple of 32")
@click.option("--batch", type=int, default=16, show_default=True)
@click.option("--workers", type=int, default=1, show_default=True, help="data-loader processes")
@click.option("--hours", type=float, default=None, help="time budget; Ultralytics fits the schedule to it")
@click.option("--project", type=click.Path(file_okay=False), default="runs/train", show_default=True)
@click.option("--name", default="exp", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--patience", type=int, default=100, show_default=True, help="early-stop epochs without gain")
@click.option("--fraction", type=float, default=1.0, show_default=True, help="share of the train split used")
@click.option("--no-cache", is_flag=True, help="do not cache decoded images in RAM")
@click.option("--threads", type=int, default=None, help="torch CPU threads (default: all cores; 1 on a busy "
              "shared machine)")
@click.option("--arg", "extra", multiple=True, metavar="KEY=VALUE", help="any other Ultralytics train argument")
@handle_errors
def yolo_cmd(data: str, model: str, epochs: int, imgsz: int, batch: int, workers: int, hours: float | None,
             project: str, name: str, seed: int, patience: int, fraction: float, no_cache: bool,
             threads: int | None, extra: tuple[str, ...]) -> None:
    import yaml

    from ..errors import InputError
    from ..train.ultralytics_train import TrainSettings, train_yolo

    more = {}
    for kv in extra:
        if "=" not in kv:
            raise InputError(f"--arg '{kv}' must be KEY=VALUE")
        k, v = kv.split("=", 1)
        more[k.strip()] = yaml.safe_load(v)
    out = train_yolo(TrainSettings(Path(data), model, epochs, imgsz, batch, workers, Path(project), name, seed,
                                   patience, hours, not no_cache, fraction, threads, more))
    click.echo(f"run folder: {out} (weights/best.pt)")


@command.command(name="fomo",
                 help="FOMO-style centroid model (MobileNetV2 0.35 blocks, heat map at 1/8), from scratch.")
@click.option("--data", type=click.Path(exists=True), required=True, help="data.yaml (clearway data convert)")
@click.option("--imgsz", type=int, default=96, show_default=True, help="square input size, multiple of 8")
@click.option("--epochs", type=int, default=60, show_default=True)
@click.option("--batch", type=int, default=32, show_default=True)
@click.option("--lr", type=float, default=3e-3, show_default=True)
@click.option("--width", type=float, default=0.35, show_default=True, help="MobileNetV2 width multiplier")
@click.option("--object-weight", type=float, default=10.0, show_default=True,
              help="loss weight of object cells against background (FOMO's imbalance weighting)")
@click.option("--minutes", type=float, default=None, help="stop after this many minutes (best epoch kept)")
@click.option("--project", type=click.Path(file_okay=False), default="runs/fomo", show_default=True)
@click.option("--name", default="exp", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--threads", type=int, default=None, help="torch CPU threads (default: all cores)")
@handle_errors
def fomo_cmd(data: str, imgsz: int, epochs: int, batch: int, lr: float, width: float, object_weight: float,
             minutes: float | None, project: str, name: str, seed: int, threads: int | None) -> None:
    from ..train.fomo import FomoSettings, train_fomo

    out = train_fomo(FomoSettings(Path(data), imgsz, epochs, batch, lr, width, object_weight, minutes,
                                  Path(project), name, seed, threads=threads))
    click.echo(f"run folder: {out} (best.pt, metrics.json)")
