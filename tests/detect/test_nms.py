import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.bench.micro.detect import reference_decode, synthetic_head
from clearway.detect.nms import decode_yolo, nms


def _iou(a, b):
    tl, br = np.maximum(a[:2], b[:2]), np.minimum(a[2:], b[2:])
    inter = np.prod(np.clip(br - tl, 0, None))
    return inter / (np.prod(a[2:] - a[:2]) + np.prod(b[2:] - b[:2]) - inter)


def test_nms_class_aware_keeps_overlapping_boxes_of_other_classes():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [0, 0, 10, 10], [50, 50, 60, 60]], np.float32)
    scores = np.array([0.9, 0.8, 0.7, 0.6], np.float32)
    assert nms(boxes, scores, np.array([0, 0, 1, 0]), 0.5, 300).tolist() == [0, 2, 3]
    assert nms(boxes, scores, None, 0.5, 300).tolist() == [0, 3]
    assert nms(boxes[:0], scores[:0], None, 0.5, 300).tolist() == []


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n_obj=st.integers(0, 20))
def test_decode_matches_textbook_reference(seed, n_obj):
    pred = synthetic_head(n_obj=n_obj, n=2000, seed=seed)
    xyxy, _scores, cls = decode_yolo(pred, 0.25, 0.45, 300)
    ref = reference_decode(pred, 0.25, 0.45)
    assert len(xyxy) == len(ref)
    ours = sorted(map(tuple, np.round(xyxy, 3)))
    theirs = sorted(map(tuple, np.round(ref, 3)))
    if ours:
        np.testing.assert_allclose(ours, theirs, atol=1e-3)
    # NMS invariant: no two kept boxes of one class overlap above the threshold
    for i in range(len(xyxy)):
        for j in range(i + 1, len(xyxy)):
            if cls[i] == cls[j]:
                assert _iou(xyxy[i], xyxy[j]) <= 0.45 + 1e-6


def test_multi_label_keeps_every_class_above_conf():
    pred = np.zeros((4 + 3, 1), np.float32)
    pred[:4, 0] = [100, 100, 20, 20]
    pred[4:, 0] = [0.6, 0.5, 0.1]
    assert decode_yolo(pred, 0.25, 0.45, 300)[2].tolist() == [0]
    assert sorted(decode_yolo(pred, 0.25, 0.45, 300, multi_label=True)[2].tolist()) == [0, 1]
