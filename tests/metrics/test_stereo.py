import math

import numpy as np
import pytest

from clearway.errors import InputError
from clearway.metrics.stereo import disparity_metrics, distance_metrics


def test_disparity_metrics_hand_computed():
    gt = np.array([[10.0, 20.0, 30.0, 0.0], [40.0, 50.0, np.inf, 60.0]])
    pred = np.array([[10.5, 23.0, 30.0, 5.0], [41.5, 0.0, 7.0, 60.0]])
    # GT valid: 10 20 30 40 50 60 (6 px); prediction valid where > 0: misses the 50 -> 5 of 6
    # errors on the 5: 0.5 3 0 1.5 0 -> EPE 1.0; > 1 px: 2 (3, 1.5); > 2 px: 1; > 3 px: 0
    m = disparity_metrics(pred, gt)
    assert m["n_gt"] == 6 and m["coverage"] == pytest.approx(5 / 6)
    assert m["epe"] == pytest.approx(1.0)
    assert m["bad1"] == pytest.approx(2 / 5) and m["bad2"] == pytest.approx(1 / 5) and m["bad3"] == 0
    assert m["bad2_all"] == pytest.approx(2 / 6)


def test_disparity_metrics_bad_inputs():
    with pytest.raises(InputError, match="shape"):
        disparity_metrics(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="ground truth has no valid"):
        disparity_metrics(np.ones((2, 2)), np.zeros((2, 2)))
    with pytest.raises(InputError, match="no valid pixel"):
        disparity_metrics(np.ones((2, 2)), np.ones((2, 2)), pred_valid=np.zeros((2, 2), bool))


def test_distance_metrics_by_range():
    gt = [10.0, 20.0, 29.0, 35.0, 50.0, 70.0]
    pred = [10.5, 19.0, np.nan, 36.0, 47.0, 70.0]
    m = distance_metrics(pred, gt)
    assert m["0-30"]["n"] == 3 and m["0-30"]["unknown"] == 1
    assert m["0-30"]["mae"] == pytest.approx(0.75)
    assert m["0-30"]["rmse"] == pytest.approx(math.sqrt((0.25 + 1.0) / 2))
    assert m["30-60"]["mae"] == pytest.approx(2.0) and m["30-60"]["rmse"] == pytest.approx(math.sqrt(5.0))
    assert m["all"]["n"] == 6 and m["all"]["mae"] == pytest.approx((0.5 + 1 + 1 + 3 + 0) / 5)
    empty = distance_metrics([np.nan], [5.0])
    assert math.isnan(empty["0-30"]["mae"]) and empty["0-30"]["unknown"] == 1
    with pytest.raises(InputError):
        distance_metrics([1.0], [1.0, 2.0])
