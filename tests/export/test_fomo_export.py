"""FOMO-style targets and metrics (pure numpy) and the onnx2tf TFLite export (when .venv-tflite exists)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from clearway.detect.fomo import blobs
from clearway.train.fomo_targets import centroid_targets, match_centroids, prf

from support.paths import REPO


def test_centroid_targets_mark_the_centre_cell():
    t = centroid_targets(np.array([[0, 8, 8, 24, 40], [1, 90, 0, 96, 4]]), 96)
    assert t.shape == (12, 12) and t[3, 2] == 1 and t[0, 11] == 2 and (t > 0).sum() == 2


def test_match_centroids_one_to_one():
    gt = np.array([[0, 0, 0, 50, 50], [0, 60, 0, 90, 30]], float)
    # two centres in the first box: one matches, the second is a false positive; the second box is missed
    assert match_centroids([(0, 10, 10), (0, 20, 20)], gt) == (1, 1, 1)
    assert match_centroids([(1, 10, 10)], gt) == (0, 1, 2)  # wrong class
    assert prf(1, 1, 1)["f1"] == pytest.approx(0.5)


def test_blobs_follow_the_decoder_rule():
    p = np.zeros((4, 4, 2), np.float32)
    p[..., 0] = 1
    p[1, 1] = p[1, 2] = [0.2, 0.8]
    (c, x, y, peak), = blobs(p, 0.5)
    assert (c, x, y, peak) == (0, pytest.approx(2.0), pytest.approx(1.5), pytest.approx(0.8))


@pytest.mark.slow
def test_tflite_int8_export_of_a_fomo_graph(tmp_path):
    exe = REPO / ".venv-tflite" / "bin" / "onnx2tf"
    if not exe.exists():
        pytest.skip(f"optional TFLite converter not installed ({exe}): make tflite-env")
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    from clearway.detect.factory import load_detector
    from clearway.export.tflite import export_tflite_int8

    rng = np.random.default_rng(0)
    w = helper.make_tensor("w", TensorProto.FLOAT, [2, 3, 8, 8], rng.normal(0, 0.1, 384).astype(np.float32))
    nodes = [helper.make_node("Conv", ["images", "w"], ["c"], strides=[8, 8]),
             helper.make_node("Softmax", ["c"], ["s"], axis=1),
             helper.make_node("Transpose", ["s"], ["scores"], perm=[0, 2, 3, 1])]
    g = helper.make_graph(nodes, "fomo", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 32, 32])],
                          [helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1, 4, 4, 2])], [w])
    model = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    src = tmp_path / "tiny.onnx"
    onnx.save(model, str(src))
    images = []
    for i in range(4):
        p = tmp_path / f"{i}.jpg"
        cv2.imwrite(str(p), rng.integers(0, 255, (40, 40, 3), dtype=np.uint8))
        images.append(p)
    out = export_tflite_int8(src, tmp_path / "tiny_int8.tflite", images, ["background", "stair"], n=4, timeout_s=900)
    assert out.is_file() and (tmp_path / "tiny_int8_labels.txt").read_text() == "background\nstair"
    det = load_detector(out)
    assert det.family == "fomo" and det.names == {1: "stair"}
    assert "int8" in det.session.inputs[0].describe()
    float_det = load_detector(src)
    img = cv2.imread(str(images[0]))
    det(img), float_det(img)
    assert np.abs(det.score_map - float_det.score_map).max() < 0.05  # int8 within a few quantisation steps
    assert Path(out).stat().st_size > 0
