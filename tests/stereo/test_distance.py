import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from clearway.errors import InputError
from clearway.stereo.distance import (
    box_depth_median,
    depth_from_disparity,
    disparity_from_depth,
    object_distances,
    shrink_boxes,
)
from clearway.types import Detections, Disparity


@given(f=st.floats(50, 5000), b=st.floats(0.01, 2.0), z=st.floats(0.3, 200.0), doffs=st.floats(0, 80))
def test_depth_disparity_round_trip(f, b, z, doffs):
    d = disparity_from_depth(z, f, b, doffs)
    assert depth_from_disparity(d, f, b, doffs) == pytest.approx(z, rel=1e-9)


@given(f=st.floats(50, 5000), b=st.floats(0.01, 2.0), d1=st.floats(0.1, 300), d2=st.floats(0.1, 300))
def test_depth_is_monotone_and_inverse_proportional(f, b, d1, d2):
    z1, z2 = depth_from_disparity(np.array([d1, d2]), f, b)
    assert z1 * d1 == pytest.approx(f * b, rel=1e-9)
    if d1 < d2:
        assert z1 > z2


@given(d=st.floats(-100, 0), doffs=st.floats(0, 50))
def test_no_depth_for_non_positive_disparity(d, doffs):
    z = depth_from_disparity(d - doffs, 700.0, 0.5, doffs)
    assert np.isnan(z)


def test_kitti_worked_example():
    # DATA.md: f*B = 384.38, d = 38.4 px -> 10.0 m
    assert depth_from_disparity(38.4, 721.5377, 0.53273) == pytest.approx(10.01, abs=0.01)


def test_shrink_boxes_central_half_and_clip():
    b = shrink_boxes(np.array([[100, 50, 200, 150], [-40, -40, 20, 20]]), 0.5, 160, 120)
    assert b[0].tolist() == [125, 75, 160, 120]  # x2, y2 clipped to the image
    assert b[1].tolist() == [0, 0, 5, 5]
    assert shrink_boxes(np.array([[10, 10, 30, 40]]), 0.5, 100, 100)[0].tolist() == [15, 17, 25, 33]
    with pytest.raises(InputError):
        shrink_boxes(np.zeros((1, 4)), 0.0, 10, 10)


def _disp(values, valid=None):
    values = np.asarray(values, np.float32)
    return Disparity(values, np.ones_like(values, bool) if valid is None else valid, 700.0, 0.5)


def test_median_in_shrunken_box_ignores_border_background():
    vals = np.full((100, 100), 5.0, np.float32)  # background 70 m
    vals[20:80, 20:80] = 35.0  # object 10 m, box drawn loosely around it
    dets = Detections([[10, 10, 90, 90]], [0.9], [2], {2: "car"})
    dist, med, count = object_distances(dets, _disp(vals), 0.5, 20, return_stats=True)
    assert med[0] == 35.0 and count[0] == 40 * 40
    assert dist[0] == pytest.approx(10.0)
    # the full box would include background but the median still holds; a 1.0 shrink counts all pixels
    assert object_distances(dets, _disp(vals), 1.0, 20, return_stats=True)[2][0] == 80 * 80


def test_too_few_valid_pixels_is_unknown():
    vals = np.full((60, 60), 20.0, np.float32)
    valid = np.zeros((60, 60), bool)
    valid[30, 30:35] = True  # 5 valid pixels in the box
    dets = Detections([[20, 20, 40, 40], [0, 0, 60, 60]], [0.9, 0.8], [0, 0])
    dist = object_distances(dets, _disp(vals, valid), 0.5, 20)
    assert np.isnan(dist).all()
    assert object_distances(dets, _disp(vals, valid), 0.5, 5)[0] == pytest.approx(700 * 0.5 / 20)
    assert object_distances(Detections.empty(), _disp(vals), 0.5, 20).shape == (0,)


def test_box_depth_median_for_lidar():
    z = np.zeros((50, 50))
    z[20:30, 20:30] = 12.0
    z[25, 25] = np.nan
    med, count = box_depth_median(z, np.array([[10, 10, 40, 40]]), 0.5)
    assert med[0] == 12.0 and count[0] == 99
