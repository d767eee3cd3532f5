"""ONNX float -> TFLite full-int8 through onnx2tf (its own venv: ``make tflite-env`` -> ``.venv-tflite``).

onnx2tf rewrites the NCHW graph as NHWC TensorFlow and quantises it with TensorFlow Lite's converter
(``-oiqt``, per-channel weights, int8 activations and int8 input/output: ``*_full_integer_quant.tflite``).
Calibration: the same detector-prepared images as the ONNX int8 model, given as ``-cind`` (NHWC
float, mean 0 / std 1 because the detector already scales to 0..1). onnx2tf also loads a 20-image
sample file for its own output check and would download it from GitHub; the file is written from
the calibration images into onnx2tf's working folder first (onnx2tf reads a local copy when present),
so nothing is downloaded. TFLite carries no ONNX metadata: the class names go to ``<stem>_labels.txt``
beside the model (the shared FOMO model's convention, read by the detector factory).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError, MissingExtraError
from .quantize import calibration_images, prepared_inputs

SAMPLE = "calibration_image_sample_data_20x128x128x3_float32.npy"


def find_onnx2tf() -> Path | None:
    """onnx2tf beside this Python, in ``$CLEARWAY_ONNX2TF``, in ``./.venv-tflite`` or on PATH."""
    for cand in (os.environ.get("CLEARWAY_ONNX2TF"), Path(sys.prefix) / "bin" / "onnx2tf",
                 Path.cwd() / ".venv-tflite" / "bin" / "onnx2tf", shutil.which("onnx2tf")):
        if cand and Path(cand).is_file():
            return Path(cand)
    return None


def export_tflite_int8(float_model: str | Path, out: str | Path, images: Sequence[Path], names: list[str],
                       n: int = 100, timeout_s: float = 1800, seed: int = 0) -> Path:
    """Write ``out`` (full-int8 TFLite) and ``<out stem>_labels.txt``; returns ``out``."""
    exe = find_onnx2tf()
    if exe is None:
        raise MissingExtraError("TFLite export needs onnx2tf and TensorFlow: run `make tflite-env` (or set "
                                "CLEARWAY_ONNX2TF to an onnx2tf executable)")
    src, dst = Path(float_model).resolve(), Path(out)
    feeds = prepared_inputs(src, calibration_images(list(images), n, seed))
    name = next(iter(feeds[0]))
    x = np.concatenate([f[name] for f in feeds])
    if x.ndim != 4 or x.shape[1] not in (1, 3):
        raise InputError(f"{src.name}: TFLite export expects an NCHW image input, got {list(x.shape)}")
    nhwc = np.ascontiguousarray(x.transpose(0, 2, 3, 1), np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        np.save(work / "calib.npy", nhwc)
        sample = np.stack([cv2.resize(nhwc[i % len(nhwc)], (128, 128)) for i in range(20)]).astype(np.float32)
        np.save(work / SAMPLE, sample.reshape(20, 128, 128, -1) if sample.ndim == 4 else sample[..., None])
        zeros, ones = "[[[[" + ",".join(["0"] * x.shape[1]) + "]]]]", "[[[[" + ",".join(["1"] * x.shape[1]) + "]]]]"
        cmd = [str(exe), "-i", str(src), "-o", str(work / "out"), "-oiqt", "-qt", "per-channel",
               "-cind", name, str(work / "calib.npy"), zeros, ones, "-n"]
        try:
            p = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=timeout_s,
                               env=dict(os.environ, CUDA_VISIBLE_DEVICES="-1", TF_CPP_MIN_LOG_LEVEL="2"))
        except subprocess.TimeoutExpired:
            raise InputError(f"onnx2tf did not finish in {timeout_s:.0f} s on {src.name}") from None
        made = work / "out" / f"{src.stem}_full_integer_quant.tflite"
        if p.returncode != 0 or not made.is_file():
            tail = (p.stdout + p.stderr)[-1500:]
            raise InputError(f"onnx2tf failed on {src.name} (exit {p.returncode}): {tail}")
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(made, dst)
    dst.with_name(f"{dst.stem}_labels.txt").write_text("\n".join(names))
    return dst
