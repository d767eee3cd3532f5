"""PyTorch checkpoints -> ONNX float (needs the training venv: torch, ultralytics).

* Ultralytics ``.pt`` -> Ultralytics' own ONNX export (static ``imgsz``, no NMS in the graph, opset 17,
  onnxslim), which embeds ``names``/``imgsz``/``stride`` metadata that the detector factory reads.
* FOMO ``best.pt`` (:mod:`clearway.train.fomo`) -> ``torch.onnx.export`` of
  :class:`~clearway.train.fomo_model.FomoExport` (input ``images [1, 3, S, S]`` RGB 0..1, output
  ``scores [1, S/8, S/8, 1 + classes]`` softmax) with ``names`` metadata ``{0: background, 1: ...}``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from ..errors import InputError, MissingExtraError
from ..train.ultralytics_train import TRAIN_ENV_HINT

OPSET = 17


def checkpoint_kind(pt: Path) -> str:
    """``"fomo"`` for a clearway FOMO checkpoint, ``"ultralytics"`` for any other ``.pt``."""
    try:
        import torch
    except ImportError as exc:
        raise MissingExtraError(f"torch is needed to export {pt.name}: {TRAIN_ENV_HINT}") from exc
    try:
        ckpt = torch.load(pt, map_location="cpu", weights_only=False)
    except Exception as exc:  # any unpickling error: not a checkpoint
        raise InputError(f"{pt}: not a PyTorch checkpoint ({exc})") from None
    return "fomo" if isinstance(ckpt, dict) and "state_dict" in ckpt and "width" in ckpt else "ultralytics"


def export_ultralytics_onnx(pt: Path, out: Path, imgsz: int | None = None) -> Path:
    from ..train.ultralytics_train import import_ultralytics

    import_ultralytics()
    from ultralytics import YOLO

    model = YOLO(str(pt))
    size = imgsz or int(model.ckpt.get("train_args", {}).get("imgsz", 640)) if getattr(model, "ckpt", None) else imgsz
    made = Path(model.export(format="onnx", imgsz=size or 640, opset=OPSET, simplify=True, dynamic=False,
                             nms=False, device="cpu"))
    if made.resolve() != out.resolve():
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(made, out)
    return out


def export_fomo_onnx(pt: Path, out: Path) -> Path:
    import onnx
    import torch

    from ..train.fomo_model import FomoExport, FomoNet

    ckpt = torch.load(pt, map_location="cpu", weights_only=False)
    names = list(ckpt["names"])
    net = FomoNet(len(names), float(ckpt["width"]))
    net.load_state_dict(ckpt["state_dict"])
    model = FomoExport(net).eval()
    size = int(ckpt["imgsz"])
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(model, (torch.zeros(1, 3, size, size),), str(out), input_names=["images"],
                      output_names=["scores"], opset_version=OPSET, dynamo=False, do_constant_folding=True)
    m = onnx.load(str(out))
    labels = {0: "background", **{i + 1: n for i, n in enumerate(names)}}
    for k, v in {"names": repr(labels), "imgsz": repr([size, size]), "task": "fomo",
                 "description": f"clearway FOMO-style MobileNetV2 x{ckpt['width']}, epoch {ckpt.get('epoch')}"}.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, str(out))
    return out


def export_onnx(pt: str | Path, out: str | Path | None = None, imgsz: int | None = None) -> tuple[Path, str]:
    """Export ``pt`` to ONNX float; returns (path, kind). Default output: beside the checkpoint."""
    src = Path(pt)
    if not src.is_file():
        raise InputError(f"{src}: no such checkpoint")
    dst = Path(out) if out else src.with_suffix(".onnx")
    kind = checkpoint_kind(src)
    if kind == "fomo":
        return export_fomo_onnx(src, dst), kind
    return export_ultralytics_onnx(src, dst, imgsz), kind
