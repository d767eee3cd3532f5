"""TFLite int8: whether a converter is installed here (Ultralytics' TFLite export and onnx2tf both need
TensorFlow, which the training venv does not carry; see docs/training.md)."""

from __future__ import annotations

import importlib.util


def tflite_status() -> str:
    """One line: what TFLite int8 export can do in this environment."""
    missing = [m for m in ("tensorflow", "onnx2tf") if importlib.util.find_spec(m) is None]
    if missing:
        return (f"not produced: {', '.join(missing)} not installed (the ONNX int8 model is the int8 deliverable; "
                "docs/training.md says why TensorFlow is not in the training venv)")
    return "converter present (onnx2tf); run it on the ONNX float model with the calibration images"
