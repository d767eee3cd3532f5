"""int8 / uint8 TFLite detectors: exact fast paths for the input (pixels -> stored values) and the
output (dequantise only what the decoder reads), checked bit-for-bit against the general float path."""

import glob

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from clearway.detect import load_detector
from clearway.detect.base import to_float_image
from clearway.detect.nms import decode_yolo
from clearway.detect.yolo import decode_yolo_stored
from clearway.errors import InputError
from clearway.runtime import TensorSpec, dequantize, open_session, pixel_quantizer, quantize

from support.paths import asset_path, shared_path

INT8_MODELS = ["yolov8n_full_integer_quant.tflite", "yolo11n_full_integer_quant.tflite",
               "ssd_mobilenet_v1_coco_quant.tflite", "fomo_face_detection.tflite"]


def _spec(dtype, scale, zp, shape=(1, 8, 8, 3)) -> TensorSpec:
    return TensorSpec("x", shape, np.dtype(dtype), np.array([scale], np.float32), np.array([zp], np.int64))


def _general(image, spec, scale, offset):
    return quantize(to_float_image(image, spec, "nhwc", scale, offset), spec)


images = arrays(np.uint8, st.tuples(st.integers(1, 12), st.integers(1, 12), st.just(3)))


@settings(max_examples=60, deadline=None)
@given(images)
def test_xor_fast_path_is_bit_identical_to_quantise(img):
    spec = _spec(np.int8, 1 / 255, -128)  # YOLOv8n / YOLO11n / FOMO full-integer inputs
    q = pixel_quantizer(spec, 1 / 255, 0.0)
    assert q is not None and q.kind == "xor"
    fast = q.tensor(img, "nhwc")
    assert fast.dtype == np.int8
    np.testing.assert_array_equal(fast, _general(img, spec, 1 / 255, 0.0))
    np.testing.assert_array_equal(fast[0], (img ^ 0x80).view(np.int8))


@settings(max_examples=60, deadline=None)
@given(images, st.sampled_from(["nhwc", "nchw"]))
def test_identity_fast_path_for_ssd_style_uint8(img, layout):
    spec = _spec(np.uint8, 0.0078125, 128)  # SSD-MobileNet quant: real = (q - 128) / 128
    scale = 0.0078125
    q = pixel_quantizer(spec, scale, -128 * scale)
    assert q is not None and q.kind == "identity"
    expect = quantize(to_float_image(img, spec, layout, scale, -128 * scale), spec)
    np.testing.assert_array_equal(q.tensor(img, layout), expect)


@settings(max_examples=80, deadline=None)
@given(images, st.sampled_from([np.int8, np.uint8]), st.floats(1e-3, 0.05), st.integers(-128, 255),
       st.floats(0.5 / 255, 2 / 255), st.floats(-1.0, 1.0))
def test_any_per_tensor_parameters_match_the_general_path(img, dtype, scale, zp, pscale, offset):
    info = np.iinfo(dtype)
    spec = _spec(dtype, scale, int(np.clip(zp, info.min, info.max)))
    q = pixel_quantizer(spec, pscale, offset)
    assert q is not None
    np.testing.assert_array_equal(q.tensor(img, "nhwc"), _general(img, spec, pscale, offset))


def test_no_fast_path_for_float_or_per_channel_inputs():
    assert pixel_quantizer(TensorSpec("f", (1, 8, 8, 3), np.dtype(np.float32)), 1 / 255, 0.0) is None
    per_channel = TensorSpec("x", (1, 8, 8, 3), np.dtype(np.int8), np.array([0.1, 0.2, 0.3], np.float32),
                             np.array([0, 0, 0]), axis=3)
    assert pixel_quantizer(per_channel, 1 / 255, 0.0) is None
    # 1/255 with zero point -127 is still exact, but not the XOR: a table lookup
    assert pixel_quantizer(_spec(np.int8, 1 / 255, -127), 1 / 255, 0.0).kind == "table"


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.002, 0.02), st.integers(-128, 0), st.floats(0.0, 0.9),
       st.booleans())
def test_stored_yolo_decode_equals_float_decode(seed, scale, zp, conf, multi_label):
    rng = np.random.default_rng(seed)
    spec = TensorSpec("y", (1, 14, 300), np.dtype(np.int8), np.array([scale], np.float32), np.array([zp]))
    q = rng.integers(-128, 128, (14, 300)).astype(np.int8)
    q[:4] = rng.integers(-60, 127, (4, 300))  # boxes: positive-ish centres and sizes
    ref = decode_yolo(dequantize(q, spec), conf, 0.45, 300, (64.0, 48.0), multi_label=multi_label)
    out = decode_yolo_stored(q, spec, conf, 0.45, 300, (64.0, 48.0), multi_label=multi_label)
    for a, b in zip(ref, out):
        np.testing.assert_array_equal(a, b)


def test_session_checks_the_dtype_of_stored_inputs():
    sess = open_session(shared_path("models", "fomo_face_detection.tflite"), threads=1)
    with pytest.raises(InputError, match="int8"):
        sess.run([np.zeros((1, 96, 96, 3), np.float32)], quantized_inputs=True)
    raw = sess.run([np.zeros((1, 96, 96, 3), np.int8)], quantized_inputs=True, quantized_outputs=True)[0]
    assert raw.dtype == np.int8


def _images() -> list[str]:
    folder = shared_path("data", "detection", "coco128_train2017_subset", "images")
    return [*sorted(glob.glob(str(folder / "*.jpg")))[:12], str(asset_path("bus.jpg")), str(asset_path("zidane.jpg"))]


@pytest.mark.parametrize("fname", INT8_MODELS)
def test_fast_paths_give_the_detections_of_the_general_path_on_real_images(fname):
    det = load_detector(shared_path("models", fname), threads=2)
    spec = det.session.inputs[0]
    n = 0
    for p in _images():
        img = cv2.imread(p)
        det.fast_io = True
        prepared = det.preprocess(img)
        assert prepared.inputs[0].dtype == spec.dtype, "the exact fast path feeds the stored values"
        fast = det.postprocess(det.infer(prepared.inputs), prepared)
        fast_map = None if det.score_map is None else det.score_map.copy()
        det.fast_io = False
        prepared = det.preprocess(img)
        assert prepared.inputs[0].dtype == np.float32
        ref = det.postprocess(det.infer(prepared.inputs), prepared)
        assert len(fast) == len(ref), p
        np.testing.assert_allclose(fast.xyxy, ref.xyxy, atol=1e-4)
        np.testing.assert_allclose(fast.confidence, ref.confidence, atol=1e-6)
        np.testing.assert_array_equal(fast.class_id, ref.class_id)
        if fast_map is not None:
            np.testing.assert_allclose(fast_map, det.score_map, atol=1e-6)
        n += len(fast)
    assert n > 0 or fname.startswith("fomo")  # the face model sees few faces in COCO


def test_yolo_int8_decodes_stored_outputs():
    det = load_detector(shared_path("models", "yolov8n_full_integer_quant.tflite"), threads=2)
    prepared = det.preprocess(cv2.imread(str(asset_path("bus.jpg"))))
    out = det.infer(prepared.inputs)
    assert out[0].dtype == np.int8  # dequantised only for the candidates above conf
    dets = det.postprocess(out, prepared)
    assert {"person", "bus"} <= set(dets.names[c] for c in dets.class_id)
