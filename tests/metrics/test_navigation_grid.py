import math

import numpy as np
import pytest

from clearway.errors import InputError
from clearway.metrics.grid import BinaryScores, cell_accuracy_map, cell_scores, frame_scores, visibility
from clearway.metrics.navigation import (
    Confusion,
    accuracy,
    action_direction,
    action_is_safe,
    false_safe_rate,
    false_unsafe_rate,
    navigation_scores,
)
from clearway.types import Action


def test_confusion_by_hand():
    # 10 frames: 6 actually safe, 4 actually unsafe (positive class = safe)
    actual = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0]
    predicted = [1, 1, 1, 1, 0, 0, 1, 0, 0, 0]
    c = Confusion.of(np.array(predicted, bool), np.array(actual, bool))
    assert (c.tp, c.fn, c.fp, c.tn) == (4, 2, 1, 3)
    assert accuracy(c) == pytest.approx(7 / 10)
    assert false_safe_rate(c) == pytest.approx(1 / 4)  # FP/(FP+TN): 1 of 4 unsafe frames called safe
    assert false_unsafe_rate(c) == pytest.approx(2 / 6)  # FN/(FN+TP): 2 of 6 safe frames called unsafe


def test_accuracy_is_weighted_mean_of_one_minus_rates():
    # accuracy = (1-FSR)*unsafe/N + (1-FUR)*safe/N, so it lies between 1-FUR and 1-FSR. Seed 003's
    # outdoor row (FSR 6.7 %, FUR 21.3 %) therefore cannot have 72.0 % accuracy (docs/eval.md).
    c = Confusion(tp=288, fn=78, fp=21, tn=292)
    assert round(100 * false_safe_rate(c), 1) == 6.7 and round(100 * false_unsafe_rate(c), 1) == 21.3
    unsafe, safe = c.fp + c.tn, c.tp + c.fn
    expect = (1 - false_safe_rate(c)) * unsafe / c.n + (1 - false_unsafe_rate(c)) * safe / c.n
    assert accuracy(c) == pytest.approx(expect)
    assert 1 - 0.213 <= accuracy(c) <= 1 - 0.067


def test_undefined_rates_are_nan_and_json_none():
    s = navigation_scores([True, True], [True, True])
    assert s.accuracy == 1 and math.isnan(s.false_safe_rate) and s.false_unsafe_rate == 0
    assert s.to_dict()["false_safe_rate"] is None


def test_direction_accuracy_and_action_mapping():
    s = navigation_scores([True, False, False], [True, False, True],
                          ["forward", "stop", "turn_left"], ["forward", "turn_left", "turn_left"])
    assert s.direction_accuracy == pytest.approx(2 / 3)
    assert action_direction(Action.SLIGHT_RIGHT) == "forward" and action_direction(Action.TURN_RIGHT) == "turn_right"
    assert action_is_safe("caution") and action_is_safe(Action.SLIGHT_LEFT)
    assert not action_is_safe(Action.STOP) and not action_is_safe("turn_left")
    with pytest.raises(InputError, match="unknown direction"):
        navigation_scores([True], [True], ["left"], ["forward"])
    with pytest.raises(InputError, match="2 predictions for 1 labels"):
        navigation_scores([True, False], [True])


def test_frame_scores_by_hand():
    empty = np.zeros((6, 8), bool)
    one = empty.copy()
    one[2, 3] = True
    grids = [one, one, empty, empty, one]
    vis = [True, False, False, True, True]
    s = frame_scores(grids, vis)
    # predicted visible: T T F F T ; actual: T F F T T -> TP 2, FP 1, TN 1, FN 1
    assert (s.tp, s.fp, s.tn, s.fn) == (2, 1, 1, 1)
    assert s.accuracy == pytest.approx(3 / 5) and s.precision == pytest.approx(2 / 3)
    assert s.recall == pytest.approx(2 / 3) and s.f1 == pytest.approx(2 / 3)
    assert visibility(grids).tolist() == [True, True, False, False, True]


def test_cell_scores_by_hand():
    gt = np.zeros((2, 2), bool)
    gt[0, 0] = True
    pred_a = np.array([[1, 1], [0, 0]], bool)  # TP 1, FP 1, TN 2
    pred_b = np.array([[0, 0], [0, 0]], bool)  # FN 1, TN 3
    s = cell_scores([pred_a, pred_b], [gt, gt])
    assert (s.tp, s.fp, s.tn, s.fn) == (1, 1, 5, 1)
    assert s.accuracy == pytest.approx(6 / 8) and s.precision == 0.5 and s.recall == 0.5
    acc = cell_accuracy_map([pred_a, pred_b], [gt, gt])
    assert acc.tolist() == [[0.5, 0.5], [1.0, 1.0]]


def test_grid_bad_input():
    with pytest.raises(InputError, match="no predicted grids"):
        frame_scores([], [])
    with pytest.raises(InputError, match="one shape"):
        cell_scores([np.zeros((6, 8)), np.zeros((3, 4))], [np.zeros((6, 8))] * 2)
    with pytest.raises(InputError, match="2 predicted grids for 1"):
        frame_scores([np.zeros((6, 8))] * 2, [True])
    assert math.isnan(BinaryScores.of(np.zeros(3, bool), np.zeros(3, bool)).precision)
