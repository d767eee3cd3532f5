import numpy as np
import pytest

from clearway.errors import InputError, ModelError
from clearway.runtime import TensorSpec, dequantize, open_session, quantize

from support.paths import shared_path


def test_quant_roundtrip_per_tensor_int8():
    spec = TensorSpec("x", (4,), np.dtype(np.int8), np.array([1 / 255], np.float32), np.array([-128]))
    q = quantize(np.array([0.0, 0.6, 1.0, 2.0]), spec)
    assert q.tolist() == [-128, 25, 127, 127]  # 0.6 -> 153-128, 1.0 -> 255-128, 2.0 saturates
    np.testing.assert_allclose(dequantize(q, spec), [0.0, 153 / 255, 1.0, 1.0], atol=1e-6)


def test_quant_per_channel_uint8():
    spec = TensorSpec("w", (2, 3), np.dtype(np.uint8), np.array([0.5, 2.0], np.float32), np.array([10, 0]), axis=0)
    x = np.array([[0.0, 1.0, 2.0], [0.0, 4.0, 8.0]])
    q = quantize(x, spec)
    assert q.tolist() == [[10, 12, 14], [0, 2, 4]]
    np.testing.assert_allclose(dequantize(q, spec), x)


def test_float_passthrough():
    spec = TensorSpec("f", (2,), np.dtype(np.float32))
    assert dequantize(np.array([1, 2]), spec).dtype == np.float32


def test_bad_model_files(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        open_session(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00" * 4096)
    with pytest.raises(ModelError, match="cannot load ONNX"):
        open_session(junk)
    txt = tmp_path / "model.txt"
    txt.write_text("x" * 100)
    with pytest.raises(ModelError, match="unsupported"):
        open_session(txt)


def test_tflite_session_dequantises_and_checks_shapes():
    sess = open_session(shared_path("models", "fast_depth_224.tflite"), threads=1)
    assert sess.inputs[0].quantized and sess.outputs[0].quantized
    out = sess.run([np.full((1, 224, 224, 3), 0.5, np.float32)])[0]
    assert out.dtype == np.float32 and out.shape == (1, 224, 224, 1) and 0 <= out.min() <= out.max() < 18.5
    with pytest.raises(InputError, match="expects shape"):
        sess.run([np.zeros((1, 100, 100, 3), np.float32)])


def test_provider_resolution_by_config_name():
    from clearway.runtime import resolve_providers

    avail = ["CUDAExecutionProvider", "OpenVINOExecutionProvider", "CPUExecutionProvider"]
    assert resolve_providers(["cuda", "openvino"], avail) == ["CUDAExecutionProvider", "OpenVINOExecutionProvider",
                                                              "CPUExecutionProvider"]
    # not installed -> skipped, CPU stays the fallback; options pass through
    assert resolve_providers(["coreml", ("cuda", {"device_id": 1})], avail) == [
        ("CUDAExecutionProvider", {"device_id": 1}), "CPUExecutionProvider"]
    assert resolve_providers(None, ["CPUExecutionProvider"]) == ["CPUExecutionProvider"]


def test_onnx_session_threads_and_fallback_provider():
    sess = open_session(shared_path("models", "FastestDet.onnx"), threads=1, providers=["cuda", "cpu"])
    assert sess.providers[-1] == "CPUExecutionProvider"
    out = sess.run([np.zeros((1, 3, 352, 352), np.float32)])[0]
    assert out.shape == (1, 85, 22, 22)


def test_tflite_raw_int8_matches_real_path():
    sess = open_session(shared_path("models", "fomo_face_detection.tflite"), threads=1)
    x = np.random.default_rng(0).integers(0, 256, (1, 96, 96, 3)).astype(np.float32)
    real = sess.run([x / 255])[0]
    raw = sess.run([(x - 128).astype(np.int8)], raw=True)[0]
    assert raw.dtype == np.int8
    np.testing.assert_allclose(real, (raw.astype(np.float32) + 128) / 256, atol=1e-7)


def test_tflite_session_is_safe_to_share_between_threads():
    from concurrent.futures import ThreadPoolExecutor

    sess = open_session(shared_path("models", "fomo_face_detection.tflite"), threads=1)
    xs = [np.full((1, 96, 96, 3), v / 255, np.float32) for v in (0, 80, 160, 240)] * 4
    serial = [sess.run([x])[0] for x in xs]
    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(lambda x: sess.run([x])[0], xs))
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a, b)
