"""Label maps: plain text files (one name per line) and the ones shipped with clearway.

Shipped maps (``clearway/models/labels/``): ``coco80.txt`` (the 80 COCO names in Ultralytics
spelling, the class order of YOLOv8/YOLO11/YOLOX/FastestDet) and ``coco91_ssd.txt`` (the 91-line
TensorFlow map indexed by COCO category id, ``???`` for unused ids; line 0 is the background).
Both were generated from facts (the COCO category list and the models' embedded names).
"""

from __future__ import annotations

import ast
import zipfile
from importlib import resources
from pathlib import Path

from ..errors import ModelError

SHIPPED = ("coco80", "coco91_ssd")


def read_labels(path: str | Path) -> list[str]:
    """Read a label file: one name per line (trailing newline optional, blank last line ignored)."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"label file not found: {p}")
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise ModelError(f"label file {p} is not UTF-8 text (byte {exc.start}; binary file?): one class name "
                         "per line expected") from None
    while lines and not lines[-1].strip():
        lines.pop()
    return [ln.strip() for ln in lines]


def shipped_labels(name: str) -> list[str]:
    """One of the label maps shipped with clearway (``"coco80"`` or ``"coco91_ssd"``)."""
    if name not in SHIPPED:
        raise ModelError(f"unknown shipped label map '{name}' (have {', '.join(SHIPPED)})")
    text = resources.files("clearway.models").joinpath("labels", f"{name}.txt").read_text(encoding="utf-8")
    return [ln.strip() for ln in text.splitlines() if ln.strip()]


def load_labels(spec: str | Path) -> list[str]:
    """A label list from a file path or a shipped map name."""
    if str(spec) in SHIPPED:
        return shipped_labels(str(spec))
    return read_labels(spec)


def _parse_names(value: str) -> dict[int, str] | None:
    try:
        names = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return None
    if isinstance(names, dict):
        return {int(k): str(v) for k, v in names.items()}
    if isinstance(names, list):
        return {i: str(v) for i, v in enumerate(names)}
    return None


def embedded_metadata(path: str | Path) -> dict[str, str]:
    """Model metadata: ONNX ``metadata_props`` or the zip (``temp_meta.txt`` etc.) Ultralytics
    appends to its TFLite exports. Empty when there is none."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".tflite":
        try:
            with zipfile.ZipFile(p) as zf:
                out: dict[str, str] = {}
                for member in zf.namelist():
                    text = zf.read(member).decode("utf-8", "replace")
                    try:
                        value = ast.literal_eval(text)
                    except (ValueError, SyntaxError):
                        out[member] = text
                        continue
                    if isinstance(value, dict):
                        out.update({str(k): v if isinstance(v, str) else repr(v) for k, v in value.items()})
                return out
        except (zipfile.BadZipFile, OSError):
            return {}
    if suffix == ".onnx":
        try:
            import onnxruntime as ort

            opts = ort.SessionOptions()
            opts.log_severity_level = 3
            sess = ort.InferenceSession(str(p), sess_options=opts, providers=["CPUExecutionProvider"])
            return dict(sess.get_modelmeta().custom_metadata_map)
        except Exception:
            return {}
    return {}


def embedded_names(path: str | Path, metadata: dict[str, str] | None = None) -> dict[int, str] | None:
    """Class names stored in the model file itself (Ultralytics exports), else ``None``."""
    meta = embedded_metadata(path) if metadata is None else metadata
    value = meta.get("names")
    return _parse_names(value) if value else None
