"""Detector options (seed 003 eq. 3.4 allow-list, Alg. 2 dilation; seed 000 grayscale) and head layouts."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clearway.detect import RELEVANT_CLASSES, dilate_boxes, load_detector
from clearway.detect.yolo import YoloDetector

from support.media import onnx_model
from support.paths import asset_path, shared_path


def test_dilate_box_seed003_alpha():
    # alpha = 0.1 on a 100x50 box: each side moves out by 5 px horizontally, 2.5 px vertically
    out = dilate_boxes(np.array([[100, 100, 200, 150]]), 0.1, (1000, 1000))
    np.testing.assert_allclose(out, [[95, 97.5, 205, 152.5]])
    np.testing.assert_allclose(dilate_boxes(np.array([[0, 0, 100, 100]]), 0.1, (90, 90)), [[0, 0, 90, 90]])


@pytest.fixture(scope="module")
def bus():
    return cv2.imread(str(asset_path("bus.jpg")))


@pytest.fixture(scope="module")
def model():
    return shared_path("models", "yolov8n_full_integer_quant.tflite")


def test_allow_list_remap_dilate_max_det(bus, model):
    base = load_detector(model).detect(bus)
    assert set(RELEVANT_CLASSES) >= set(base.class_name)
    only_bus = load_detector(model, classes=["bus", "car"]).detect(bus)
    assert only_bus.class_name.tolist() == ["bus"]
    remapped = load_detector(model, class_map={"bus": "vehicle", "person": "pedestrian"}).detect(bus)
    assert sorted(remapped.class_name.tolist()) == ["pedestrian"] * 4 + ["vehicle"]
    same_id = load_detector(model, class_map={"bus": "car"}).detect(bus)
    assert same_id.class_id[same_id.class_name == "car"].tolist() == [2]  # takes car's id
    dil = load_detector(model, dilate=0.1).detect(bus)
    np.testing.assert_allclose(dil.xyxy, dilate_boxes(base.xyxy, 0.1, bus.shape[:2]), atol=1e-4)
    assert len(load_detector(model, max_det=2).detect(bus)) == 2
    high = load_detector(model, conf=0.8).detect(bus)
    assert (high.confidence >= 0.8).all() and len(high) == 4


def test_grayscale_mode_still_finds_the_bus_and_people(bus, model):
    dets = load_detector(model, grayscale=True).detect(bus)
    names = dets.class_name.tolist()
    assert names.count("person") >= 3 and "bus" in names


def _head(n=50, nc=3, normalised=False, size=320):
    pred = np.zeros((4 + nc, n), np.float32)
    pred[0] = np.linspace(5, size - 5, n)
    pred[1] = np.linspace(5, size - 5, n)[::-1]
    pred[2:4] = 10
    pred[4 + 1, 10] = 0.9  # one object of class 1 at candidate 10
    if normalised:
        pred[:4] /= size
    return pred


@pytest.mark.parametrize("normalised", [False, True])
@pytest.mark.parametrize("channels_last", [False, True])
def test_yolo_head_layouts_and_box_units(tmp_path, normalised, channels_last):
    pred = _head(normalised=normalised)
    out = pred.T[None] if channels_last else pred[None]
    path = onnx_model(tmp_path / "head.onnx", [1, 3, 320, 320], {"output0": out})
    det = load_detector(path, family="yolo", labels=["a", "b", "c"])
    assert isinstance(det, YoloDetector)
    img = np.zeros((320, 320, 3), np.uint8)
    d = det.detect(img)
    assert det.normalised is normalised
    assert d.class_name.tolist() == ["b"]
    cx, cy = np.linspace(5, 315, 50)[10], np.linspace(5, 315, 50)[::-1][10]
    np.testing.assert_allclose(d.xyxy[0], [cx - 5, cy - 5, cx + 5, cy + 5], atol=1e-3)


def test_nms_built_in_head_and_dynamic_input_size(tmp_path):
    rows = np.zeros((1, 300, 6), np.float32)
    rows[0, 0] = [10, 20, 110, 220, 0.9, 0]
    rows[0, 1] = [300, 300, 400, 420, 0.3, 5]
    rows[0, 2] = [0, 0, 50, 50, 0.01, 2]  # below conf
    path = onnx_model(tmp_path / "nms.onnx", ["batch", 3, "h", "w"], {"output0": rows})
    det = load_detector(path, input_size=640)  # recognised as yolo (NMS head), size from config
    assert det.head == "nms" and det.input_hw == (640, 640)
    img = np.zeros((640, 640, 3), np.uint8)
    prepared = det.preprocess(img)
    assert prepared.inputs[0].shape == (1, 3, 640, 640)
    d = det.detect(img)
    assert d.class_name.tolist() == ["person", "bus"]
    np.testing.assert_allclose(d.xyxy, rows[0, :2, :4])
    small = load_detector(path, input_size=320)
    assert small.preprocess(img).inputs[0].shape == (1, 3, 320, 320)
