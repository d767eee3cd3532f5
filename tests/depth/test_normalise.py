"""Nearness normalisation (seed 002 §3.3, seed 003 eq. 3.3) and the depth metrics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from clearway.depth.normalise import (
    CONSTANT_NEARNESS,
    UNKNOWN_NEARNESS,
    clip_inplace,
    normalise,
    order_statistics,
    percentiles,
    resize_map,
    to_inverse,
    to_nearness,
)
from clearway.errors import InputError
from clearway.metrics.depth import depth_metrics

# --------------------------------------------------------------------------- normalisation


def test_minmax_is_eq_3_3():
    a = np.array([[2.0, 4.0], [6.0, 10.0]], np.float32)
    n = normalise(a)
    np.testing.assert_allclose(n.nearness, [[0.0, 0.25], [0.5, 1.0]])
    assert (n.lo, n.hi, n.degenerate) == (2.0, 10.0, False)


def test_percentile_resists_a_hot_pixel():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (50, 50)).astype(np.float32)
    a[0, 0] = 1e6
    assert np.median(normalise(a).nearness) < 1e-5  # min-max squashed by the hot pixel
    robust = normalise(a, "percentile", (1, 99)).nearness
    assert 0.4 < np.median(robust) < 0.6 and robust[0, 0] == 1.0


def test_depth_output_becomes_inverse():
    np.testing.assert_allclose(to_inverse(np.array([[1.0, 2.0, 4.0]]), "depth"), [[1.0, 0.5, 0.25]])
    np.testing.assert_allclose(to_inverse(np.array([[0.0, 2.0]]), "depth"), [[0.5, 0.5]])  # 0 clamped to min > 0
    n = to_nearness(np.array([[1.0, 2.0, 4.0]], np.float32), "depth")
    np.testing.assert_allclose(n.nearness, [[1.0, 1 / 3, 0.0]], atol=1e-6)
    n = to_nearness(np.array([[1.0, 2.0, 4.0]], np.float32), "inverse_depth")
    np.testing.assert_allclose(n.nearness, [[0.0, 1 / 3, 1.0]], atol=1e-6)


def test_non_finite_pixels_are_unknown_and_near():
    a = np.array([[1.0, np.nan, 3.0], [np.inf, -np.inf, 2.0]], np.float32)
    n = normalise(a)
    np.testing.assert_array_equal(n.valid, [[True, False, True], [False, False, True]])
    np.testing.assert_allclose(n.nearness, [[0.0, UNKNOWN_NEARNESS, 1.0], [UNKNOWN_NEARNESS, UNKNOWN_NEARNESS, 0.5]])
    with pytest.raises(InputError, match="no finite value"):
        normalise(np.full((3, 3), np.nan, np.float32))


def test_constant_map_is_neutral():
    n = normalise(np.full((4, 5), 7.0, np.float32))
    assert n.degenerate and np.all(n.nearness == CONSTANT_NEARNESS)
    assert np.all(to_nearness(np.zeros((4, 4), np.float32), "depth").nearness == CONSTANT_NEARNESS)


def test_bicubic_resize_keeps_nan_regions():
    a = np.arange(16, dtype=np.float32).reshape(4, 4)
    a[0, 0] = np.nan
    r = resize_map(a, (8, 8))
    assert r.shape == (8, 8) and np.isnan(r[:2, :2]).all() and np.isfinite(r[4:, 4:]).all()


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 60_000), st.floats(0, 100), st.floats(0, 100), st.integers(0, 2**32 - 1),
       st.sampled_from(["normal", "ties", "sorted", "reversed", "constant"]))
def test_percentiles_are_numpys(n, q1, q2, seed, kind):
    rng = np.random.default_rng(seed)
    v = {"normal": lambda: rng.standard_normal(n), "ties": lambda: np.round(rng.standard_normal(n) * 3),
         "sorted": lambda: np.sort(rng.exponential(1.0, n) ** 4), "reversed": lambda: np.sort(rng.random(n))[::-1],
         "constant": lambda: np.full(n, 2.5)}[kind]().astype(np.float32)
    q = (min(q1, q2), max(q1, q2))
    assert percentiles(v, q) == tuple(float(x) for x in np.percentile(v, q))


def test_order_statistics_survive_an_unrepresentative_sample():
    """The strided sample sees only huge values here, so its bracket misses: the count notices and
    the whole array is partitioned (still exact)."""
    n = 50_176
    v = np.random.default_rng(0).random(n).astype(np.float32)
    v[:: n // 2048] = 1e6  # every sampled position
    ks = [1003, 1004, 49171, 49172]
    np.testing.assert_array_equal(order_statistics(v, ks), np.partition(v, ks)[ks])
    assert percentiles(v, (2, 98)) == tuple(float(x) for x in np.percentile(v, (2, 98)))


def test_clip_inplace_is_np_clip():
    rng = np.random.default_rng(1)
    a = (rng.standard_normal((359, 640)) * 2).astype(np.float32)
    expect = np.clip(a, -0.5, 1.0)
    out = clip_inplace(a, -0.5, 1.0, finite=True)
    assert out is a and np.array_equal(a, expect)
    b = a.copy()
    b[::7, ::5] = np.nan  # NaN needs numpy's clip: OpenCV's min/max would not keep it
    np.testing.assert_array_equal(clip_inplace(b.copy(), 0.0, 0.5), np.clip(b, 0.0, 0.5))


@settings(max_examples=50, deadline=None)
@given(arrays(np.float32, (6, 7), elements=st.floats(-1e4, 1e4, width=32)))
def test_nearness_is_always_in_unit_range(a):
    for method in ("minmax", "percentile"):
        n = normalise(a, method).nearness
        assert n.dtype == np.float32 and n.min() >= 0 and n.max() <= 1


# --------------------------------------------------------------------------- metrics


def test_metrics_exact_values():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])  # 0 = no GT
    pred = np.array([[1.0, 2.5], [3.0, 99.0]])
    m = depth_metrics(pred, gt, scaling="none")
    assert m.n == 3 and m.scale == 1.0
    assert m.abs_rel == pytest.approx((0 + 0.25 + 0.25) / 3)
    assert m.rmse == pytest.approx(np.sqrt((0 + 0.25 + 1.0) / 3))
    assert m.delta1 == pytest.approx(1 / 3)  # 2.5/2 = 1.25 is not < 1.25, 4/3 > 1.25
    assert m.spearman == pytest.approx(1.0)


def test_median_scaling_removes_scale():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 10, (20, 20))
    m = depth_metrics(gt * 3.7, gt)
    assert m.scale == pytest.approx(1 / 3.7) and m.abs_rel == pytest.approx(0, abs=1e-12) and m.delta1 == 1.0
    inv = depth_metrics(1.0 / gt, gt, pred_kind="inverse")
    assert inv.abs_rel == pytest.approx(0, abs=1e-12) and inv.spearman == pytest.approx(1.0)
    rev = depth_metrics(1.0 / gt, gt)  # nearness-like values scored as depth: ordering reversed
    assert rev.spearman == pytest.approx(-1.0)


def test_metrics_bad_input():
    with pytest.raises(InputError, match="no valid pixel"):
        depth_metrics(np.ones((3, 3)), np.zeros((3, 3)))
    with pytest.raises(InputError, match="no valid pixel"):
        depth_metrics(np.ones((3, 3)), np.full((3, 3), np.nan))
    with pytest.raises(InputError, match="shape"):
        depth_metrics(np.ones((3, 3)), np.ones((3, 4)))
    with pytest.raises(InputError, match="no finite positive"):
        depth_metrics(np.full((3, 3), np.nan), np.ones((3, 3)))
    m = depth_metrics(np.ones((2, 2)), np.array([[1.0, 2.0], [3.0, 4.0]]), mask=np.array([[1, 1], [0, 0]], bool))
    assert m.n == 2


def test_per_metric_functions_used_by_eval():
    from clearway.metrics.depth import abs_rel, delta1, median_scale, rmse, spearman

    p, g = np.array([1.0, 2.5, 3.0]), np.array([1.0, 2.0, 4.0])
    assert abs_rel(p, g) == pytest.approx((0 + 0.25 + 0.25) / 3)
    assert rmse(p, g) == pytest.approx(np.sqrt(1.25 / 3))
    assert delta1(p, g) == pytest.approx(1 / 3) and delta1(p, g, threshold=1.5) == 1.0
    assert spearman(p, g) == pytest.approx(1.0) and spearman(-p, g) == pytest.approx(-1.0)
    assert np.isnan(spearman(np.ones(3), g))
    assert median_scale(p, g) == pytest.approx(2.0 / 2.5)
    with pytest.raises(InputError):
        abs_rel(np.zeros(0), np.zeros(0))
