"""``train_fomo``: the open FOMO-style trainer (PyTorch, CPU) for the MCU tier.

Data: the ``train`` and ``val`` splits of a YOLO ``data.yaml``; every image is resized whole to
``imgsz x imgsz`` (as :class:`~clearway.detect.fomo.FomoDetector` feeds it) and kept in memory.
Targets: the cell holding each box centroid is ``1 + class`` (FOMO trains on centroids, not boxes).
Loss: cross-entropy with object cells weighted ``object_weight`` against background (FOMO's answer to
the ~100:1 imbalance of empty cells). Adam, cosine learning rate, best epoch by validation centroid F1
at ``conf = 0.5``. Output in ``<project>/<name>``: ``best.pt`` (state dict + settings + class names),
``results.csv`` (one row per epoch) and ``metrics.json``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..datasets.yolo import read_yolo
from ..detect.fomo import blobs
from ..errors import ConfigError, InputError, MissingExtraError
from .fomo_targets import augment, centroid_targets, match_centroids, prf
from .ultralytics_train import TRAIN_ENV_HINT


@dataclass
class FomoSettings:
    data: Path
    imgsz: int = 96
    epochs: int = 60
    batch: int = 32
    lr: float = 3e-3
    width: float = 0.35
    object_weight: float = 10.0
    minutes: float | None = None
    project: Path = Path("runs/fomo")
    name: str = "exp"
    seed: int = 0
    conf: float = 0.5
    threads: int | None = None  # torch CPU threads (None: all cores)


def load_split(data: Path, split: str, size: int) -> tuple[np.ndarray, list[np.ndarray], list[str]]:
    """Images ``(N, S, S, 3)`` RGB uint8 and boxes ``(k, 5)`` (class, x1, y1, x2, y2 in model pixels)."""
    ds, splits = read_yolo(data)
    if split not in splits or not splits[split]:
        raise InputError(f"{data}: no '{split}' split")
    ids = {n: i for i, n in enumerate(ds.classes)}
    by_path = {s.image: s for s in ds.samples}
    images, boxes = [], []
    for p in splits[split]:
        s = by_path.get(p)
        if s is None:
            continue
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if bgr is None:
            continue
        images.append(cv2.cvtColor(cv2.resize(bgr, (size, size), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB))
        sx, sy = size / s.width, size / s.height
        boxes.append(np.array([[ids[b.name], b.x1 * sx, b.y1 * sy, b.x2 * sx, b.y2 * sy] for b in s.boxes],
                              np.float64).reshape(-1, 5))
    return np.stack(images), boxes, ds.classes


def evaluate_probs(probs: np.ndarray, boxes: list[np.ndarray], conf: float, stride: int = 8) -> dict[str, float]:
    """Centroid precision / recall / F1 of softmax maps ``(N, h, w, C)`` against boxes in model pixels."""
    tp = fp = fn = 0
    for p, b in zip(probs, boxes):
        pred = [(c, x * stride, y * stride) for c, x, y, _ in blobs(p, conf)]
        t, f, n = match_centroids(pred, b)
        tp, fp, fn = tp + t, fp + f, fn + n
    return prf(tp, fp, fn)


def train_fomo(s: FomoSettings) -> Path:
    """Train from scratch; returns the run folder."""
    if s.imgsz < 32 or s.imgsz % 8 or s.epochs < 1 or s.batch < 1 or not 0 < s.width <= 1.4:
        raise ConfigError(f"train fomo: imgsz a multiple of 8 (>= 32), epochs and batch >= 1, width in (0, 1.4]; "
                          f"got imgsz={s.imgsz}, epochs={s.epochs}, batch={s.batch}, width={s.width}")
    try:
        import torch
        from torch import nn
    except ImportError as exc:
        raise MissingExtraError(f"torch is needed to train the FOMO model: {TRAIN_ENV_HINT}") from exc
    from .fomo_model import FomoNet

    run = Path(s.project) / s.name
    if run.exists():
        raise InputError(f"run folder {run} exists: choose another --name")
    xtr, btr, names = load_split(Path(s.data), "train", s.imgsz)
    xva, bva, _ = load_split(Path(s.data), "val", s.imgsz)
    run.mkdir(parents=True)
    torch.manual_seed(s.seed)
    torch.set_num_threads(s.threads or max(1, os.cpu_count() or 1))
    rng = np.random.default_rng(s.seed)
    net = FomoNet(len(names), s.width)
    weight = torch.tensor([1.0] + [s.object_weight] * len(names))
    loss_fn = nn.CrossEntropyLoss(weight=weight)
    opt = torch.optim.Adam(net.parameters(), lr=s.lr, weight_decay=1e-4)
    steps = s.epochs * math.ceil(len(xtr) / s.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=s.lr, total_steps=steps, pct_start=0.1)
    xv = torch.from_numpy(xva).permute(0, 3, 1, 2).float() / 255
    best, rows, t0 = -1.0, [], time.monotonic()
    print(f"FOMO-style MobileNetV2 x{s.width}: {sum(p.numel() for p in net.parameters())} parameters, "
          f"{len(xtr)} train / {len(xva)} val images at {s.imgsz}px, classes {names}", flush=True)
    for epoch in range(1, s.epochs + 1):
        net.train()
        order = rng.permutation(len(xtr))
        total = 0.0
        for i in range(0, len(order), s.batch):
            idx = order[i:i + s.batch]
            ims, tg = [], []
            for j in idx:
                im, b = augment(xtr[j], btr[j], rng)
                ims.append(im)
                tg.append(centroid_targets(b, s.imgsz))
            x = torch.from_numpy(np.stack(ims)).permute(0, 3, 1, 2).float() / 255
            y = torch.from_numpy(np.stack(tg))
            loss = loss_fn(net(x), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        net.eval()
        with torch.no_grad():
            probs = torch.softmax(net(xv), 1).permute(0, 2, 3, 1).numpy()
        m = evaluate_probs(probs, bva, s.conf)
        row = {"epoch": epoch, "loss": total / len(xtr), "val_precision": m["precision"], "val_recall": m["recall"],
               "val_f1": m["f1"], "minutes": (time.monotonic() - t0) / 60}
        rows.append(row)
        f1 = 0.0 if math.isnan(m["f1"]) else m["f1"]
        if f1 > best:
            best = f1
            torch.save({"state_dict": net.state_dict(), "names": names, "imgsz": s.imgsz, "width": s.width,
                        "epoch": epoch, "settings": {k: str(v) for k, v in asdict(s).items()}}, run / "best.pt")
        print(f"epoch {epoch}/{s.epochs} loss {row['loss']:.4f} val centroid P {m['precision']:.3f} "
              f"R {m['recall']:.3f} F1 {m['f1']:.3f} ({row['minutes']:.1f} min)", flush=True)
        if s.minutes and row["minutes"] >= s.minutes:
            print(f"time budget of {s.minutes} min reached after epoch {epoch}", flush=True)
            break
    with (run / "results.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary: dict[str, Any] = {"best_val_centroid_f1": best, "epochs_run": len(rows), "classes": names,
                               "imgsz": s.imgsz, "width": s.width}
    (run / "metrics.json").write_text(json.dumps(summary, indent=2))
    return run
