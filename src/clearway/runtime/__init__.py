"""Model runtimes behind one small interface: ONNX Runtime and LiteRT (TFLite).

``open_session(path)`` picks the runtime from the file suffix. Sessions expose
their tensors as :class:`TensorSpec` and take / return *real* (float) values,
quantising inputs and dequantising outputs themselves (``raw=True`` skips it;
``quantized_inputs`` / ``quantized_outputs`` skip one side). :func:`pixel_quantizer` turns
``uint8`` pixels into an 8-bit input's stored values exactly, :func:`code_values` lets a decoder
compare stored output codes and dequantise only what it keeps.
"""

from .quant import PixelQuantizer, TensorSpec, code_values, dequantize, pixel_quantizer, pixels_to_real, quantize
from .session import PROVIDER_ALIASES, OnnxSession, Session, TFLiteSession, open_session, resolve_providers

__all__ = ["PROVIDER_ALIASES", "OnnxSession", "PixelQuantizer", "Session", "TFLiteSession", "TensorSpec",
           "code_values", "dequantize", "open_session", "pixel_quantizer", "pixels_to_real", "quantize",
           "resolve_providers"]
