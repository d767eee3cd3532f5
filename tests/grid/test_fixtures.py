"""The grid on real fixtures: COCO ground-truth boxes and a TUM RGB-D depth map."""

import json

import numpy as np
import pytest

from clearway.bench.micro.grid import reference_project
from clearway.grid import block_reduce, cell_nearest, project_boxes, project_dense

from support.paths import shared_path


def test_coco_ground_truth_boxes_match_reference():
    data = json.loads(shared_path("data", "detection", "coco128_train2017_subset", "instances_subset.json").read_text())
    images = {im["id"]: im for im in data["images"]}
    boxes: dict[int, list] = {i: [] for i in images}
    for a in data["annotations"]:
        x, y, w, h = a["bbox"]
        boxes[a["image_id"]].append([x, y, x + w, y + h])
    checked = 0
    for image_id, im in images.items():
        b = np.array(boxes[image_id], np.float32).reshape(-1, 4)
        size = (im["width"], im["height"])
        for rows, cols in [(6, 8), (3, 4), (6, 6), (9, 12)]:
            got = project_boxes(b, size, rows, cols, 0.0)
            assert (got == np.array(reference_project(b, size, rows, cols))).all(), (im["file_name"], rows, cols)
            checked += 1
    assert checked == 4 * len(images) == 160


def test_tum_depth_dense_projection_and_nearest():
    cv2 = pytest.importorskip("cv2")
    raw = cv2.imread(str(shared_path("data", "depth", "tum_rgbd", "TUM_depth.png")), cv2.IMREAD_UNCHANGED)
    depth = np.where(raw > 0, raw / 5000.0, np.nan).astype(np.float32)
    near = cell_nearest(depth, None, 6, 8)
    assert depth.shape == (480, 640)  # 80 x 80 pixel cells
    for r in range(6):
        for c in range(8):
            cell = depth[r * 80:(r + 1) * 80, c * 80:(c + 1) * 80]
            want = np.nanmin(cell) if np.isfinite(cell).any() else np.nan
            np.testing.assert_equal(near[r, c], np.float32(want))
    nearness = np.nan_to_num(1.0 / depth, nan=0.0)
    nearness = nearness / nearness.max()
    occ = project_dense(nearness, 6, 8, threshold=0.5, mode="share", share=0.9)
    share = block_reduce((nearness >= 0.5).astype(np.float32), 6, 8, "mean")
    np.testing.assert_array_equal(occ, (share > 0) & (share >= 0.9))
    assert 0 < occ.sum() < 48 and 1.4 < np.nanmin(near) < 10
