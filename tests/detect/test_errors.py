"""Bad inputs give clear ClearwayError subclasses naming the problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clearway.detect import load_detector
from clearway.errors import ConfigError, InputError, ModelError
from clearway.runtime import open_session

from support.media import onnx_model
from support.paths import shared_path


def test_truncated_and_non_model_files(tmp_path):
    data = shared_path("models", "yolov8n_full_integer_quant.tflite").read_bytes()
    trunc = tmp_path / "trunc.tflite"
    trunc.write_bytes(data[: len(data) // 3])
    with pytest.raises(ModelError, match="cannot load TFLite model"):
        load_detector(trunc)
    onnx_trunc = tmp_path / "trunc.onnx"
    onnx_trunc.write_bytes(shared_path("models", "yolox_nano.onnx").read_bytes()[:5000])
    with pytest.raises(ModelError, match="cannot load ONNX model"):
        load_detector(onnx_trunc)
    text = tmp_path / "notes.onnx"
    text.write_text("this is not a model\n" * 10)
    with pytest.raises(ModelError, match="cannot load ONNX"):
        load_detector(text)
    with pytest.raises(ModelError, match="unknown model 'no-such-model'.*known:"):
        load_detector("no-such-model")
    with pytest.raises(ModelError, match="model file not found"):
        load_detector(tmp_path / "missing.onnx")


def test_unknown_signature_lists_tensors(tmp_path):
    path = onnx_model(tmp_path / "odd.onnx", [1, 3, 64, 64], {"embedding": np.zeros((1, 128))})
    with pytest.raises(ModelError) as exc:
        load_detector(path)
    msg = str(exc.value)
    assert "unknown detector signature" in msg and "images: [1, 3, 64, 64] float32" in msg
    assert "embedding: [1, 128] float32" in msg and "detector.family" in msg


@pytest.mark.parametrize(("image", "match"), [
    (np.zeros((0, 0, 3), np.uint8), "too small|HxW"),
    (np.zeros((1, 1, 3), np.uint8), "too small"),
    (np.zeros((64, 64, 4), np.uint8), "HxWx3"),
    (np.zeros((64, 64, 3), np.uint16), "uint8"),
    (None, "None"),
    ("bus.jpg", "numpy array"),
])
def test_bad_images(image, match):
    det = load_detector(shared_path("models", "FastestDet.onnx"))
    with pytest.raises(InputError, match=match):
        det.detect(image)


def test_gray_2d_image_is_accepted():
    det = load_detector(shared_path("models", "FastestDet.onnx"))
    assert len(det.detect(np.full((120, 160), 90, np.uint8))) == 0


def test_wrong_delegate_path(tmp_path):
    model = shared_path("models", "fomo_face_detection.tflite")
    with pytest.raises(ModelError, match="delegate library not found: /nonexistent/libvx_delegate.so"):
        open_session(model, delegate="/nonexistent/libvx_delegate.so")
    with pytest.raises(ModelError, match="delegate library not found"):
        load_detector(model, delegate=str(tmp_path / "libnpu.so"))
    fake = tmp_path / "libfake_delegate.so"
    fake.write_bytes(b"\x7fELF not really")
    with pytest.raises(ModelError, match="cannot load delegate"):
        open_session(model, delegate=str(fake), delegate_options={"cache_file_path": str(tmp_path / "c")})


def test_bad_delegate_libraries_fail_without_litert_finaliser_noise(tmp_path, monkeypatch):
    """A file that is no loadable library, or a library that is no LiteRT delegate, is a ModelError naming
    why, and no half-built LiteRT ``Delegate`` is left whose ``__del__`` raises ("Exception ignored")."""
    import ctypes.util
    import gc
    import sys

    model = shared_path("models", "fomo_face_detection.tflite")
    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    fake = tmp_path / "libfake_delegate.so"
    fake.write_bytes(b"\x7fELF not really")
    with pytest.raises(ModelError, match="cannot load delegate .*libfake_delegate.so: .*not a loadable library"):
        open_session(model, delegate=str(fake))
    libm = ctypes.util.find_library("m")
    lib = next((p for p in (f"/lib/x86_64-linux-gnu/{libm}", f"/usr/lib/x86_64-linux-gnu/{libm}",
                            f"/lib/aarch64-linux-gnu/{libm}", f"/usr/lib/{libm}") if libm and Path(p).is_file()), None)
    if lib is not None:
        with pytest.raises(ModelError, match="not a LiteRT external delegate .*tflite_plugin_create_delegate"):
            open_session(model, delegate=lib)
    gc.collect()
    assert [str(u.exc_value) for u in unraisable] == []


def test_bad_options():
    path = shared_path("models", "FastestDet.onnx")
    with pytest.raises(ConfigError, match="not in the model's label map"):
        load_detector(path, classes=["person", "hovercraft"])
    with pytest.raises(ConfigError, match="detector.conf"):  # the check is the config model's
        load_detector(path, conf=1.5)
    with pytest.raises(ModelError, match="unknown detector family"):
        load_detector(path, family="rcnn")
    with pytest.raises(ModelError, match="fixed input"):
        load_detector(shared_path("models", "yolov8n_int8.onnx"), input_size=320)


def test_family_forced_on_wrong_model_is_a_model_error():
    with pytest.raises(ModelError, match="SSD post-process models have 4 outputs"):
        load_detector(shared_path("models", "FastestDet.onnx"), family="ssd")


def test_pt_without_ultralytics_names_the_extra(tmp_path):
    import importlib.util

    from clearway.errors import MissingExtraError

    if importlib.util.find_spec("ultralytics") is not None:
        pytest.skip("ultralytics is installed here")
    pt = tmp_path / "yolov8n.pt"
    pt.write_bytes(b"\x80\x02not a real checkpoint" * 10)
    with pytest.raises(MissingExtraError, match=r"clearway\[ultralytics\]"):
        load_detector(pt)


def test_anchor_based_yolov5_head_is_refused(tmp_path):
    path = onnx_model(tmp_path / "v5.onnx", [1, 3, 320, 320], {"output0": np.zeros((1, 3 * 2100, 85))})
    with pytest.raises(ModelError, match="anchor-based YOLOv5"):
        load_detector(path)
