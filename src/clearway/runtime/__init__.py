"""Model runtimes behind one small interface: ONNX Runtime and LiteRT (TFLite).

``open_session(path)`` picks the runtime from the file suffix. Sessions expose
their tensors as :class:`TensorSpec` and take / return *real* (float) values,
quantising inputs and dequantising outputs themselves (``raw=True`` skips it).
"""

from .quant import TensorSpec, dequantize, quantize
from .session import PROVIDER_ALIASES, OnnxSession, Session, TFLiteSession, open_session, resolve_providers

__all__ = ["PROVIDER_ALIASES", "OnnxSession", "Session", "TFLiteSession", "TensorSpec", "dequantize",
           "open_session", "quantize", "resolve_providers"]
