import math

import pytest

from clearway.timing import Stats, measure


def test_stats_hand_computed():
    s = Stats.of([1.0, 2.0, 3.0, 4.0, 10.0])
    assert (s.n, s.median, s.mean, s.min, s.max) == (5, 3.0, 4.0, 1.0, 10.0)
    assert s.std == pytest.approx(math.sqrt((9 + 4 + 1 + 0 + 36) / 4))
    assert s.p95 == pytest.approx(8.8)
    assert Stats.of([]).n == 0


def test_measure_counts_calls():
    calls = []
    s = measure(lambda: calls.append(1), runs=10, warmup=3, inner=2)
    assert len(calls) == 3 + 20 and s.n == 10 and s.median >= 0
