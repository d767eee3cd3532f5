"""Every fixture model through the registry / path API on bus.jpg and zidane.jpg.

The ``ref_*`` functions decode each model independently, following shared/models/MODELS.md
literally (their own resize, (de)quantisation, grid decode and a greedy NMS loop), and the
clearway detections must match them box for box within a few pixels.
"""

from __future__ import annotations

from collections import Counter

import cv2
import numpy as np
import pytest

from clearway.detect import load_detector
from clearway.runtime import open_session

from support.paths import asset_path, shared_path

TOL_PX = 3.0


@pytest.fixture
def registry_env(monkeypatch, tmp_path):
    monkeypatch.setenv("CLEARWAY_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))


def _img(name):
    img = cv2.imread(str(asset_path(name)))
    assert img is not None
    return img


# ----------------------------------------------------------------------------- reference decoders


def _greedy(boxes, scores, classes, iou, agnostic=False):
    order = list(np.argsort(-scores, kind="stable"))  # int8 scores tie: lowest anchor index first
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        rest = []
        for j in order:
            if not agnostic and classes[j] != classes[i]:
                rest.append(j)
                continue
            tl = np.maximum(boxes[i, :2], boxes[j, :2])
            br = np.minimum(boxes[i, 2:], boxes[j, 2:])
            inter = np.prod(np.clip(br - tl, 0, None))
            u = np.prod(boxes[i, 2:] - boxes[i, :2]) + np.prod(boxes[j, 2:] - boxes[j, :2]) - inter
            if inter / u <= iou:
                rest.append(j)
        order = rest
    return keep


def _ref_letterbox(img, size, centre=True):
    h, w = img.shape[:2]
    r = min(size / h, size / w)
    nw, nh = round(w * r), round(h * r)
    canvas = np.full((size, size, 3), 114, np.uint8)
    left = round((size - nw) / 2 - 0.1) if centre else 0
    top = round((size - nh) / 2 - 0.1) if centre else 0
    canvas[top:top + nh, left:left + nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)
    return canvas, nw / w, nh / h, left, top


def ref_yolo(path, img, conf=0.25, iou=0.45):
    """MODELS.md 'YOLOv8n / YOLO11n full-integer TFLite' and 'YOLOv8n dynamic-int8 ONNX'."""
    canvas, sx, sy, left, top = _ref_letterbox(img, 640)
    rgb = canvas[:, :, ::-1]
    if path.suffix == ".tflite":
        from ai_edge_litert.interpreter import Interpreter

        it = Interpreter(model_path=str(path))
        it.allocate_tensors()
        d_in, d_out = it.get_input_details()[0], it.get_output_details()[0]
        it.set_tensor(d_in["index"], (rgb.astype(np.int16) - 128).astype(np.int8)[None])  # q = pixel - 128
        it.invoke()
        scale, zp = d_out["quantization"]
        out = (it.get_tensor(d_out["index"]).astype(np.float32) - zp) * scale
        out = out[0]
        out[:4] *= 640  # normalised to the 640 input
    else:
        import onnxruntime as ort

        s = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        x = (rgb.astype(np.float32) / 255).transpose(2, 0, 1)[None]
        out = s.run(None, {"images": x})[0][0]  # pixels of the 640 input
    cls = out[4:].argmax(0)
    score = out[4:].max(0)
    m = score > conf
    cx, cy, bw, bh = out[:4, m]
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], 1)
    keep = _greedy(boxes, score[m], cls[m], iou)
    b = boxes[keep]
    b = np.stack([(b[:, 0] - left) / sx, (b[:, 1] - top) / sy, (b[:, 2] - left) / sx, (b[:, 3] - top) / sy], 1)
    return b, score[m][keep], cls[m][keep]


def ref_ssd(path, img, conf=0.4):
    """MODELS.md 'SSD-MobileNet v1 COCO quant': plain resize, raw uint8 pixels, ymin/xmin/ymax/xmax."""
    from ai_edge_litert.interpreter import Interpreter

    it = Interpreter(model_path=str(path))
    it.allocate_tensors()
    x = cv2.resize(img, (300, 300))[:, :, ::-1][None].copy()
    it.set_tensor(it.get_input_details()[0]["index"], x)
    it.invoke()
    o = {d["name"]: it.get_tensor(d["index"]) for d in it.get_output_details()}
    n = int(o["TFLite_Detection_PostProcess:3"][0])
    boxes = o["TFLite_Detection_PostProcess"][0][:n]
    cls = o["TFLite_Detection_PostProcess:1"][0][:n].astype(int)
    sc = o["TFLite_Detection_PostProcess:2"][0][:n]
    h, w = img.shape[:2]
    b = np.stack([boxes[:, 1] * w, boxes[:, 0] * h, boxes[:, 3] * w, boxes[:, 2] * h], 1)
    m = sc >= conf
    return b[m], sc[m], cls[m]


def ref_fastestdet(path, img, conf=0.65, iou=0.45):
    """MODELS.md 'FastestDet': BGR, INTER_AREA resize, /255; obj**0.6 * cls**0.4; agnostic NMS."""
    import onnxruntime as ort

    s = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = (cv2.resize(img, (352, 352), interpolation=cv2.INTER_AREA).astype(np.float32) / 255).transpose(2, 0, 1)[None]
    feat = s.run(None, {"input.1": x})[0][0].transpose(1, 2, 0)  # 22 x 22 x 85
    H, W = img.shape[:2]
    boxes, scores, classes = [], [], []
    for gy in range(22):
        for gx in range(22):
            c = feat[gy, gx]
            score = c[0] ** 0.6 * c[5:].max() ** 0.4
            if score > conf:
                cx, cy = (gx + np.tanh(c[1])) / 22, (gy + np.tanh(c[2])) / 22
                bw, bh = 1 / (1 + np.exp(-c[3])), 1 / (1 + np.exp(-c[4]))
                boxes.append([(cx - bw / 2) * W, (cy - bh / 2) * H, (cx + bw / 2) * W, (cy + bh / 2) * H])
                scores.append(score)
                classes.append(c[5:].argmax())
    boxes, scores, classes = np.clip(np.array(boxes), 0, [W, H, W, H]), np.array(scores), np.array(classes)
    keep = _greedy(boxes, scores, classes, iou, agnostic=True)
    return boxes[keep], scores[keep], classes[keep]


def ref_yolox(path, img, conf=0.3, iou=0.45):
    """MODELS.md 'YOLOX-Nano': top-left letterbox, BGR 0-255, grid + stride decode, obj * cls."""
    import onnxruntime as ort

    s = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    h, w = img.shape[:2]
    r = min(416 / h, 416 / w)
    canvas = np.full((416, 416, 3), 114, np.uint8)
    rs = cv2.resize(img, (int(w * r), int(h * r)), interpolation=cv2.INTER_LINEAR)
    canvas[:rs.shape[0], :rs.shape[1]] = rs
    o = s.run(None, {"images": canvas.astype(np.float32).transpose(2, 0, 1)[None]})[0][0]
    grids, strides = [], []
    for st in (8, 16, 32):
        n = 416 // st
        for gy in range(n):
            for gx in range(n):
                grids.append((gx, gy))
                strides.append(st)
    grids, strides = np.array(grids, np.float32), np.array(strides, np.float32)[:, None]
    xy = (o[:, :2] + grids) * strides
    wh = np.exp(o[:, 2:4]) * strides
    score = o[:, 4] * o[:, 5:].max(1)
    cls = o[:, 5:].argmax(1)
    m = score > conf
    boxes = np.concatenate([xy[m] - wh[m] / 2, xy[m] + wh[m] / 2], 1) / r
    keep = _greedy(boxes, score[m], cls[m], iou)
    return boxes[keep], score[m][keep], cls[m][keep]


# ----------------------------------------------------------------------------- comparisons


def _assert_same(dets, ref, h, w, tol=TOL_PX):
    rb, rs, rc = ref
    rb = np.clip(rb, 0, [w, h, w, h])
    assert len(dets) == len(rb), (dets.to_list(), rb, rs, rc)
    used = set()
    for b, c, s in zip(dets.xyxy, dets.class_id, dets.confidence):
        cand = [j for j in range(len(rb)) if j not in used and rc[j] == c]
        assert cand, f"no reference box of class {c}"
        j = min(cand, key=lambda k: np.abs(rb[k] - b).max())
        assert np.abs(rb[j] - b).max() <= tol, (b, rb[j])
        assert abs(rs[j] - s) < 0.02
        used.add(j)


CASES = [
    # registry name, file, reference, kwargs, {image: expected Counter at conf}
    ("clearway-yolov8n-int8-tflite", "yolov8n_full_integer_quant.tflite", ref_yolo, {},
     {"bus.jpg": {"bus": 1, "person": 4}, "zidane.jpg": {"person": 2, "tie": 2}}),
    ("clearway-yolo11n-int8-tflite", "yolo11n_full_integer_quant.tflite", ref_yolo, {},
     {"bus.jpg": {"bus": 1, "person": 4}, "zidane.jpg": {"person": 2, "tie": 1}}),
    ("clearway-yolov8n-int8-onnx", "yolov8n_int8.onnx", ref_yolo, {},
     {"bus.jpg": {"bus": 1, "person": 4}, "zidane.jpg": {"person": 2, "tie": 1}}),
    ("clearway-fastestdet", "FastestDet.onnx", ref_fastestdet, {"conf": 0.65},
     {"bus.jpg": {"bus": 1, "person": 3}, "zidane.jpg": {"person": 2, "tie": 1}}),
    ("clearway-yolox-nano", "yolox_nano.onnx", ref_yolox, {"conf": 0.3},
     {"bus.jpg": {"bus": 1, "person": 3}, "zidane.jpg": {"person": 2, "tie": 2}}),
]


@pytest.mark.parametrize(("name", "fname", "ref", "kw", "expected"), CASES, ids=[c[0] for c in CASES])
def test_fixture_models_match_reference_decoding(registry_env, name, fname, ref, kw, expected):
    det = load_detector(name, **kw)  # through the registry (found via CLEARWAY_MODEL_PATH, sha256 checked)
    names = det.names
    for image_name, want in expected.items():
        img = _img(image_name)
        dets = det.detect(img)
        assert Counter(dets.class_name.tolist()) == Counter(want), (image_name, dets.to_list())
        ref_out = ref(shared_path("models", fname), img, **({"conf": kw["conf"]} if kw else {}))
        _assert_same(dets, ref_out, *img.shape[:2])
        assert {names[int(c)] for c in dets.class_id} == set(want)


def test_ssd_label_offset_and_reference(registry_env):
    det = load_detector("clearway-ssd-mobilenet-v1-quant", conf=0.4)
    for image_name, people, extra in (("bus.jpg", 4, "truck"), ("zidane.jpg", 2, "tie")):
        img = _img(image_name)
        dets = det.detect(img)
        rb, _rs, rc = ref_ssd(shared_path("models", "ssd_mobilenet_v1_coco_quant.tflite"), img)
        labelmap = shared_path("models", "ssd_mobilenet_v1_coco_labelmap.txt").read_text().splitlines()
        assert dets.class_name.tolist() == [labelmap[c + 1] for c in rc]  # labelmap[int(class) + 1]
        np.testing.assert_allclose(dets.xyxy, np.clip(rb, 0, [img.shape[1], img.shape[0]] * 2), atol=0.5)
        counts = Counter(dets.class_name.tolist())
        assert counts["person"] >= people and counts[extra] >= 1


def test_fomo_face_heatmap_and_centroids(registry_env):
    det = load_detector("clearway-fomo-face", conf=0.5)
    assert det.names == {1: "face"}
    zidane, bus = _img("zidane.jpg"), _img("bus.jpg")
    right = zidane[:, 1280 - 720:]  # right square crop: the right-hand person's face
    dets = det.detect(right)
    assert det.score_map.shape == (12, 12) and det.score_map.max() > 0.9
    assert len(dets) >= 1 and dets.class_name[0] == "face"
    # independent: the peak cell of the raw output, p = (q + 128) / 256, centre of that cell
    sess = open_session(shared_path("models", "fomo_face_detection.tflite"))
    x = cv2.resize(right, (96, 96), interpolation=cv2.INTER_AREA)[:, :, ::-1]
    q = sess.run([(x.astype(np.int16) - 128).astype(np.int8)[None]], raw=True)[0][0]
    p = (q[..., 1].astype(np.float32) + 128) / 256
    np.testing.assert_allclose(det.score_map, p, atol=1e-6)
    r, c = np.unravel_index(p.argmax(), p.shape)
    cx, cy = (c + 0.5) * 720 / 12, (r + 0.5) * 720 / 12
    best = dets[np.argmax(dets.confidence)]
    assert np.hypot(*(best.center[0] - [cx, cy])) < 720 / 12  # within one cell of the peak cell centre
    # a pavement crop without faces: nothing
    empty = det.detect(bus[850:1080, 0:230])
    assert len(empty) == 0 and det.score_map.max() < 0.05


def test_path_api_and_int8_onnx_vs_tflite_agree():
    img = _img("bus.jpg")
    a = load_detector(shared_path("models", "yolov8n_int8.onnx")).detect(img)
    b = load_detector(shared_path("models", "yolov8n_full_integer_quant.tflite")).detect(img)
    assert sorted(a.class_name.tolist()) == sorted(b.class_name.tolist())
    for box, c in zip(a.xyxy, a.class_id):
        same = b.xyxy[b.class_id == c]
        ious = []
        for o in same:
            tl, br = np.maximum(box[:2], o[:2]), np.minimum(box[2:], o[2:])
            inter = np.prod(np.clip(br - tl, 0, None))
            ious.append(inter / (np.prod(box[2:] - box[:2]) + np.prod(o[2:] - o[:2]) - inter))
        assert max(ious) > 0.85
