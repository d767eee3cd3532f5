"""Inference sessions: ONNX Runtime and LiteRT (``ai-edge-litert``, else ``tflite-runtime``)."""

from __future__ import annotations

import os
import threading
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, MissingExtraError, ModelError
from .quant import TensorSpec, dequantize, quantize

_ORT_TYPES = {
    "tensor(float)": np.float32,
    "tensor(float16)": np.float16,
    "tensor(double)": np.float64,
    "tensor(int8)": np.int8,
    "tensor(uint8)": np.uint8,
    "tensor(int32)": np.int32,
    "tensor(int64)": np.int64,
    "tensor(bool)": np.bool_,
}


class Session(ABC):
    """A loaded model. ``run`` takes and returns real-valued arrays in graph order."""

    backend: str = ""

    def __init__(self, path: Path):
        self.path = path
        self.inputs: list[TensorSpec] = []
        self.outputs: list[TensorSpec] = []

    @abstractmethod
    def _invoke(self, arrays: list[np.ndarray]) -> list[np.ndarray]: ...

    def run(self, inputs: Sequence[np.ndarray] | Mapping[str, np.ndarray], raw: bool = False, *,
            quantized_inputs: bool = False, quantized_outputs: bool = False) -> list[np.ndarray]:
        """Run the model.

        Args:
            inputs: one array per input (or a name -> array mapping), real values
                unless ``raw``; shapes must match the model's fixed dimensions.
            raw: pass inputs through and return outputs as stored (no (de)quantisation).
            quantized_inputs: the inputs already hold the stored values (each array's dtype
                must be its tensor's storage dtype); the outputs are still dequantised.
            quantized_outputs: return the outputs as stored (the caller dequantises what it reads).
        """
        if isinstance(inputs, Mapping):
            try:
                inputs = [inputs[s.name] for s in self.inputs]
            except KeyError as exc:
                raise InputError(f"{self.path.name}: missing input {exc}; model inputs are "
                                 f"{[s.name for s in self.inputs]}") from None
        if len(inputs) != len(self.inputs):
            raise InputError(f"{self.path.name}: expected {len(self.inputs)} inputs, got {len(inputs)}")
        arrays = []
        for x, spec in zip(inputs, self.inputs):
            x = np.asarray(x)
            fixed = [(i, d) for i, d in enumerate(spec.shape) if d > 0]
            if x.ndim != len(spec.shape) or any(x.shape[i] != d for i, d in fixed):
                raise InputError(f"{self.path.name}: input '{spec.name}' expects shape {list(spec.shape)}, "
                                 f"got {list(x.shape)}")
            if quantized_inputs and not raw and x.dtype != spec.dtype:
                raise InputError(f"{self.path.name}: input '{spec.name}' given as stored values must be "
                                 f"{np.dtype(spec.dtype).name}, got {x.dtype}")
            arrays.append(np.ascontiguousarray(x if raw or quantized_inputs else quantize(x, spec)))
        outs = self._invoke(arrays)
        return outs if raw or quantized_outputs else [dequantize(o, s) for o, s in zip(outs, self.outputs)]

    def describe(self) -> str:
        lines = [f"{self.path.name} ({self.backend})"]
        lines += [f"  in  {s.describe()}" for s in self.inputs]
        lines += [f"  out {s.describe()}" for s in self.outputs]
        return "\n".join(lines)


PROVIDER_ALIASES = {
    "cpu": "CPUExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "tensorrt": "TensorrtExecutionProvider",
    "openvino": "OpenVINOExecutionProvider",
    "coreml": "CoreMLExecutionProvider",
    "directml": "DmlExecutionProvider",
    "dml": "DmlExecutionProvider",
    "rocm": "ROCMExecutionProvider",
    "qnn": "QNNExecutionProvider",
    "xnnpack": "XnnpackExecutionProvider",
}


def resolve_providers(providers: Sequence[str | tuple[str, Mapping[str, Any]]] | None,
                      available: Sequence[str]) -> list[str | tuple[str, dict[str, Any]]]:
    """Map config names (``"cuda"``, ``"openvino"``, full EP names, or ``(name, options)``) to the
    installed ONNX Runtime execution providers, in the given order; CPU is always the last fallback.

    Providers that are not installed are skipped (the session's ``providers`` attribute tells
    what was actually used).
    """
    chosen: list[str | tuple[str, dict[str, Any]]] = []
    for item in providers or ["CPUExecutionProvider"]:
        name, opts = (item[0], dict(item[1])) if isinstance(item, (tuple, list)) else (item, {})
        full = PROVIDER_ALIASES.get(str(name).lower(), str(name))
        if full in available and full not in [c if isinstance(c, str) else c[0] for c in chosen]:
            chosen.append((full, opts) if opts else full)
    if "CPUExecutionProvider" not in [c if isinstance(c, str) else c[0] for c in chosen]:
        chosen.append("CPUExecutionProvider")
    return chosen


class OnnxSession(Session):
    """ONNX Runtime session; execution providers are tried in the given order."""

    backend = "onnxruntime"

    def __init__(self, path: Path, threads: int | None = None, providers: Sequence[str] | None = None):
        super().__init__(path)
        import onnxruntime as ort

        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
            opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        self.requested_providers = list(providers or ["CPUExecutionProvider"])
        chosen = resolve_providers(providers, ort.get_available_providers())
        try:
            self._sess = ort.InferenceSession(str(path), sess_options=opts, providers=chosen)
        except Exception as exc:
            raise ModelError(f"cannot load ONNX model {path}: {exc}") from None
        self.providers = self._sess.get_providers()
        self.metadata: dict[str, str] = dict(self._sess.get_modelmeta().custom_metadata_map)
        self.inputs = [self._spec(t) for t in self._sess.get_inputs()]
        self.outputs = [self._spec(t) for t in self._sess.get_outputs()]
        self._names = [t.name for t in self.outputs]

    @staticmethod
    def _spec(t: Any) -> TensorSpec:
        shape = tuple(d if isinstance(d, int) and d > 0 else -1 for d in t.shape)
        return TensorSpec(t.name, shape, np.dtype(_ORT_TYPES.get(t.type, np.float32)))

    def _invoke(self, arrays: list[np.ndarray]) -> list[np.ndarray]:
        feed = {s.name: a for s, a in zip(self.inputs, arrays)}
        return list(self._sess.run(self._names, feed))


def _litert() -> tuple[Any, Any]:
    try:
        from ai_edge_litert.interpreter import Interpreter, load_delegate
    except ImportError:
        try:
            from tflite_runtime.interpreter import Interpreter, load_delegate  # type: ignore[no-redef]
        except ImportError:
            raise MissingExtraError(
                "running .tflite models needs LiteRT: pip install 'clearway[tflite]' "
                "(ai-edge-litert; tflite-runtime also works)"
            ) from None
    return Interpreter, load_delegate


DELEGATE_SYMBOLS = ("tflite_plugin_create_delegate", "tflite_plugin_destroy_delegate")
"""The entry points of a LiteRT external delegate (``external_delegate_interface.h``)."""


def check_delegate_library(path: str) -> None:
    """Raise :class:`ModelError` unless ``path`` loads as a shared library exporting :data:`DELEGATE_SYMBOLS`.

    Checked before LiteRT's ``load_delegate``: its ``Delegate`` raises from ``__init__`` on such a file
    and its ``__del__`` then raises again ("Exception ignored in Delegate.__del__") on top of the error.
    """
    import ctypes

    try:
        lib = ctypes.CDLL(path)
    except OSError as exc:
        raise ModelError(f"cannot load delegate {path}: not a loadable library for this machine ({exc})") from None
    missing = [name for name in DELEGATE_SYMBOLS if not hasattr(lib, name)]
    if missing:
        raise ModelError(f"cannot load delegate {path}: not a LiteRT external delegate (no {', '.join(missing)})")


class TFLiteSession(Session):
    """LiteRT interpreter with optional external delegate (e.g. an NPU's ``libvx_delegate.so``)."""

    backend = "litert"

    def __init__(self, path: Path, threads: int | None = None, delegate: str | None = None,
                 delegate_options: Mapping[str, str] | None = None):
        super().__init__(path)
        Interpreter, load_delegate = _litert()
        delegates = []
        if delegate:
            if not os.path.isfile(delegate):
                raise ModelError(f"delegate library not found: {delegate} (give the path of the delegate "
                                 "shared library, e.g. /usr/lib/libvx_delegate.so on an i.MX8M Plus)")
            check_delegate_library(delegate)
            try:
                delegates.append(load_delegate(delegate, dict(delegate_options or {})))
            except Exception as exc:
                raise ModelError(f"cannot load delegate {delegate}: {exc}") from None
        self.delegate = delegate
        self._lock = threading.Lock()  # one interpreter is not re-entrant; ORT sessions are
        try:
            self._interp = Interpreter(model_path=str(path), num_threads=threads,
                                       experimental_delegates=delegates or None)
            self._interp.allocate_tensors()
        except Exception as exc:
            raise ModelError(f"cannot load TFLite model {path}: {exc}") from None
        self._refresh()

    def _refresh(self) -> None:
        self._in = self._interp.get_input_details()
        self._out = self._interp.get_output_details()
        self.inputs = [self._spec(d) for d in self._in]
        self.outputs = [self._spec(d) for d in self._out]

    def resize_input(self, index: int, shape: Sequence[int]) -> None:
        """Give a dynamic input a concrete shape (for models exported with a dynamic size)."""
        try:
            self._interp.resize_tensor_input(self._in[index]["index"], [int(s) for s in shape], strict=True)
            self._interp.allocate_tensors()
        except Exception as exc:
            raise ModelError(f"{self.path.name}: cannot resize input {index} to {list(shape)}: {exc}") from None
        self._refresh()

    @staticmethod
    def _spec(d: Mapping[str, Any]) -> TensorSpec:
        q = d.get("quantization_parameters") or {}
        scales = np.asarray(q.get("scales", []), np.float32)
        zps = np.asarray(q.get("zero_points", []), np.int64)
        quantized = scales.size > 0 and np.issubdtype(np.dtype(d["dtype"]), np.integer)
        sig = d.get("shape_signature")
        shape = tuple(int(s) for s in (sig if sig is not None and len(sig) else d["shape"]))
        return TensorSpec(
            d["name"], shape, np.dtype(d["dtype"]),
            scales if quantized else None,
            zps if quantized else None,
            int(q.get("quantized_dimension", 0)) if quantized and scales.size > 1 else None,
        )

    def _invoke(self, arrays: list[np.ndarray]) -> list[np.ndarray]:
        with self._lock:
            for d, a in zip(self._in, arrays):
                self._interp.set_tensor(d["index"], a)
            self._interp.invoke()
            return [self._interp.get_tensor(d["index"]).copy() for d in self._out]


def open_session(path: str | Path, *, threads: int | None = None, providers: Sequence[str] | None = None,
                 delegate: str | None = None, delegate_options: Mapping[str, str] | None = None) -> Session:
    """Load ``.onnx`` with ONNX Runtime or ``.tflite`` with LiteRT; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    if path.stat().st_size < 16:
        raise ModelError(f"{path} is too small to be a model ({path.stat().st_size} bytes)")
    suffix = path.suffix.lower()
    if suffix == ".onnx":
        return OnnxSession(path, threads, providers)
    if suffix == ".tflite":
        return TFLiteSession(path, threads, delegate, delegate_options)
    raise ModelError(f"unsupported model format '{suffix}' for {path} (expected .onnx or .tflite)")
