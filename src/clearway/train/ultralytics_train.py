"""``train_yolo``: Ultralytics detection training that never downloads anything.

Model: a local ``.pt`` (fine-tune) or a model YAML (``yolov8n.yaml`` from Ultralytics' package, or a
path), trained from scratch. Before Ultralytics starts, everything it would fetch is ruled out:

* a ``.pt`` that is not a local file (Ultralytics would download it) -> refused, with what to pass;
* a data.yaml with missing images (Ultralytics would run its ``download`` script) -> refused;
* AMP's check (downloads ``yolo11n.pt``) -> ``amp=False`` on CPU; plots (download ``Arial.ttf``) -> off
  unless the font is already in Ultralytics' config folder;
* ``YOLO_OFFLINE=1`` (no hub / telemetry) and ``YOLO_AUTOINSTALL=false`` (no pip installs).

CPU-friendly defaults: 320 px, batch 16, 1 data-loader worker, RAM image cache, ``torch`` threads =
cores (``threads``: on a shared, oversubscribed machine 1 thread is several times faster, as
OpenMP threads spin-wait for each other). Output in ``<project>/<name>`` exactly as Ultralytics
writes it (``weights/best.pt``, ``results.csv``, ``args.yaml``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..datasets.yolo import load_data_yaml, resolved_data_yaml
from ..errors import ConfigError, InputError, MissingExtraError

TRAIN_ENV_HINT = ("the training stack (torch CPU, torchvision, ultralytics) lives in its own venv: run "
                  "`make train-env`, then use .venv-train/bin/clearway")


@dataclass
class TrainSettings:
    """Training settings; every field maps onto the Ultralytics argument of the same name."""

    data: Path
    model: str = "yolov8n.yaml"
    epochs: int = 30
    imgsz: int = 320
    batch: int = 16
    workers: int = 1
    project: Path = Path("runs/train")
    name: str = "exp"
    seed: int = 0
    patience: int = 100
    hours: float | None = None  # Ultralytics `time`: stop (and fit the LR schedule) after this many hours
    cache: bool = True
    fraction: float = 1.0
    threads: int | None = None  # torch CPU threads (None: all cores)
    extra: dict[str, Any] = field(default_factory=dict)


def offline_environment() -> None:
    """Environment switches that keep Ultralytics off the network and off pip (set before importing it)."""
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ["YOLO_AUTOINSTALL"] = "false"
    os.environ.setdefault("YOLO_VERBOSE", "true")


def import_ultralytics():
    """Import ultralytics (offline, torchvision fallback of :mod:`.torch_compat`) or explain how to get it."""
    offline_environment()
    try:
        import torch  # noqa: F401
    except ImportError as exc:
        raise MissingExtraError(f"torch is needed for training: {TRAIN_ENV_HINT}") from exc
    from .torch_compat import import_torchvision

    try:
        import_torchvision()
        import ultralytics
    except ImportError as exc:
        raise MissingExtraError(f"ultralytics is needed for training: {TRAIN_ENV_HINT}") from exc
    return ultralytics


def resolve_model(model: str) -> tuple[str, bool]:
    """(model argument for Ultralytics, from_scratch). Refuses anything that would be downloaded."""
    p = Path(model)
    if p.suffix == ".pt":
        if not p.is_file():
            raise InputError(f"model '{model}' is not a local file and Ultralytics would download it: pass a .pt "
                             "you have (fine-tuning) or a model YAML such as yolov8n.yaml (from scratch, "
                             "no weights needed)")
        return str(p.resolve()), False
    if p.suffix in (".yaml", ".yml"):
        if p.is_file():
            return str(p.resolve()), True
        from ultralytics.nn.tasks import yaml_model_load

        try:
            yaml_model_load(model)  # resolves yolov8n.yaml -> the packaged yolov8.yaml at scale n
            return model, True
        except (FileNotFoundError, OSError):
            raise InputError(f"model YAML '{model}' is neither a file nor one of Ultralytics' model configs "
                             "(e.g. yolov8n.yaml, yolo11n.yaml)") from None
    raise InputError(f"model '{model}' must be a local .pt file or a model .yaml")


def check_data(data: Path) -> dict[str, Any]:
    """The data.yaml with every split present on disk (so Ultralytics never runs its ``download``)."""
    doc = load_data_yaml(data)
    for split in ("train", "val"):
        if not doc.get(split):
            raise InputError(f"{data}: needs a '{split}' split (clearway data convert writes one)")
        for entry in doc[split] if isinstance(doc[split], list) else [doc[split]]:
            p = Path(str(entry))
            p = p if p.is_absolute() else doc["root"] / p
            if not p.exists():
                raise InputError(f"{data}: {split} entry '{entry}' does not exist ({p}); nothing is downloaded: "
                                 "convert the dataset first (clearway data convert)")
    return doc


def train_yolo(s: TrainSettings) -> Path:
    """Train; returns the run folder (``weights/best.pt`` inside)."""
    if s.epochs < 1 or s.imgsz < 32 or s.imgsz % 32 or s.batch < 1:
        raise ConfigError(f"train: epochs >= 1, batch >= 1 and imgsz a multiple of 32 (got epochs={s.epochs}, "
                          f"imgsz={s.imgsz}, batch={s.batch})")
    check_data(Path(s.data))
    if Path(s.model).suffix == ".pt":
        resolve_model(s.model)  # refuse a download before loading the heavy stack
    import_ultralytics()
    import torch
    from ultralytics import YOLO
    from ultralytics.utils import USER_CONFIG_DIR

    model_arg, scratch = resolve_model(s.model)
    project = Path(s.project).resolve()
    run_dir = project / s.name
    if run_dir.exists():
        raise InputError(f"run folder {run_dir} exists: choose another --name")
    data_yaml = resolved_data_yaml(s.data, project / f".{s.name}.data.yaml")
    torch.set_num_threads(s.threads or max(1, os.cpu_count() or 1))
    font = (Path(USER_CONFIG_DIR) / "Arial.ttf").is_file()
    args: dict[str, Any] = dict(data=str(data_yaml), epochs=s.epochs, imgsz=s.imgsz, batch=s.batch,
                                workers=s.workers, project=str(project), name=s.name, exist_ok=False,
                                seed=s.seed, deterministic=True, patience=s.patience, device="cpu", amp=False,
                                plots=font, cache="ram" if s.cache else False, pretrained=False,
                                fraction=s.fraction, verbose=True)
    if s.hours:
        args["time"] = s.hours
    args.update(s.extra)
    model = YOLO(model_arg)
    model.train(**args)
    trainer = getattr(model, "trainer", None)
    out = Path(getattr(trainer, "save_dir", run_dir))
    data_yaml.unlink(missing_ok=True)
    (out / "clearway.txt").write_text(f"model {s.model} ({'from scratch' if scratch else 'fine-tuned'})\n"
                                      f"data {Path(s.data).resolve()}\n")
    return out
