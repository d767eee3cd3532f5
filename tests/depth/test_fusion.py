"""Seed 003 Alg. 3 (fusion) and eq. 3.6-3.8 (forward path) on hand-built maps."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from clearway.config import FusionConfig
from clearway.depth import forward_path, fusion
from clearway.depth.forward_path import CAUTION_FORWARD, SAFE_FORWARD, STOP_TURN, nav_region, obstacle_density
from clearway.depth.fusion import dilate_boxes
from clearway.errors import InputError
from clearway.types import Action

# the pure functions take every threshold explicitly; these tests use the config's defaults (the seed's values)
F = FusionConfig()
TAUS = {"tau_nav": F.tau_nav, "tau_conf": F.tau_conf}


def fuse(nearness, sigma, det_map, **kw):
    return fusion.fuse(nearness, sigma, det_map, **{"tau_u": F.tau_u, "clip": (F.clip_low, F.clip_high),
                                                    "clip_mode": F.clip_mode, "blur": F.blur,
                                                    "half_resolution": F.half_resolution, **kw})


def depth_likelihood(nearness, clip=(F.clip_low, F.clip_high), mode=F.clip_mode):
    return fusion.depth_likelihood(nearness, clip, mode)


def rasterize_detections(xyxy, shape_hw, **kw):
    return fusion.rasterize_detections(xyxy, shape_hw, **{"dilate": F.dilate, **kw})


def classify(rho, sigma_avg):
    return forward_path.classify(rho, sigma_avg, F.tau_nav, F.tau_conf)


def decide_forward(obstacle_map, sigma=None, **kw):
    return forward_path.decide_forward(obstacle_map, sigma, **{**TAUS, **kw})

# --------------------------------------------------------------------------- Alg. 3


def test_clip_bounds_of_l_depth():
    n = np.array([[0.0, 0.39, 0.4, 0.6, 0.8, 0.81, 1.0]], np.float32)
    np.testing.assert_allclose(depth_likelihood(n), [[0.4, 0.4, 0.4, 0.6, 0.8, 0.8, 0.8]], atol=1e-7)
    np.testing.assert_allclose(depth_likelihood(n, mode="rescale"), [[0, 0, 0, 0.5, 1, 1, 1]], atol=1e-6)
    with pytest.raises(InputError):
        depth_likelihood(n, clip=(0.8, 0.4))


def test_uncertainty_mask_selects_depth_or_detections():
    # 1 x 6 maps, no blur: confident pixels take clipped nearness, the others L_det
    near = np.array([[0.1, 0.5, 0.95, 0.1, 0.5, 0.95]], np.float32)
    sigma = np.array([[0.0, 0.29, 0.2999, 0.3, 0.5, 1.0]], np.float32)  # sigma < 0.3 is confident (strict)
    det = np.array([[1.0, 1.0, 0.0, 1.0, 0.0, 1.0]], np.float32)
    out = fuse(near, sigma, det, blur=1)
    np.testing.assert_array_equal(out.confident, [[True, True, True, False, False, False]])
    np.testing.assert_allclose(out.obstacle_map, [[0.4, 0.5, 0.8, 1.0, 0.0, 1.0]], atol=1e-7)


def test_no_uncertainty_means_all_confident():
    near = np.linspace(0, 1, 20, dtype=np.float32).reshape(4, 5)
    out = fuse(near, None, np.ones_like(near), blur=1)
    assert out.confident.all()
    np.testing.assert_allclose(out.obstacle_map, np.clip(near, 0.4, 0.8))


def test_gaussian_5x5_smoothing():
    rng = np.random.default_rng(1)
    near = rng.random((30, 40)).astype(np.float32)
    sigma = rng.random((30, 40)).astype(np.float32) * 0.6
    det = (rng.random((30, 40)) > 0.5).astype(np.float32)
    raw = np.where(sigma < 0.3, np.clip(near, 0.4, 0.8), det).astype(np.float32)
    expect = cv2.GaussianBlur(raw, (5, 5), 0, borderType=cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(fuse(near, sigma, det).obstacle_map, expect, atol=1e-6)


def test_half_resolution_matches_on_smooth_input_and_keeps_size():
    yy, xx = np.mgrid[0:60, 0:80].astype(np.float32)
    near = (xx / 79.0).astype(np.float32)
    sigma = np.where(yy < 30, 0.0, 0.5).astype(np.float32)
    det = np.zeros_like(near)
    full = fuse(near, sigma, det)
    half = fuse(near, sigma, det, half_resolution=True)
    assert half.obstacle_map.shape == (60, 80) and half.confident.shape == (60, 80)
    assert np.abs(full.obstacle_map - half.obstacle_map)[5:25, 5:-5].max() < 0.02
    assert half.obstacle_map[50, 40] == pytest.approx(0.0, abs=1e-6)


def test_fusion_rejects_bad_inputs():
    a = np.zeros((4, 4), np.float32)
    with pytest.raises(InputError, match="differ in shape"):
        fuse(a, a, np.zeros((4, 5), np.float32))
    with pytest.raises(InputError, match="NaN"):
        fuse(np.full((4, 4), np.nan, np.float32), a, a)
    with pytest.raises(InputError, match="odd"):
        fuse(a, a, a, blur=4)
    # unknown sigma (NaN/inf) is not confident: the detection map decides there
    out = fuse(np.ones((1, 2), np.float32), np.array([[np.nan, np.inf]], np.float32), np.zeros((1, 2)), blur=1)
    assert not out.confident.any() and np.all(out.obstacle_map == 0)


def test_rasterize_and_dilate():
    m = rasterize_detections(np.array([[2, 1, 5, 3]]), (6, 8))
    expect = np.zeros((6, 8), np.float32)
    expect[1:3, 2:5] = 1
    np.testing.assert_array_equal(m, expect)
    # seed 003 alpha = 0.1: a 100 x 50 box grows by 10 % (5 px and 2.5 px per side)
    np.testing.assert_allclose(dilate_boxes(np.array([[100, 100, 200, 150]]), 0.1), [[95, 97.5, 205, 152.5]])
    np.testing.assert_allclose(dilate_boxes(np.array([[0, 0, 10, 10]]), 0.5, (8, 8)), [[0, 0, 8, 8]])
    conf = rasterize_detections(np.array([[0, 0, 4, 4], [2, 2, 6, 6]]), (6, 6), confidence=np.array([0.3, 0.9]))
    assert conf[3, 3] == pytest.approx(0.9) and conf[0, 0] == pytest.approx(0.3) and conf[5, 0] == 0
    assert rasterize_detections(np.zeros((0, 4)), (3, 3)).sum() == 0


# --------------------------------------------------------------------------- eq. 3.6-3.8


def test_nav_region_is_eq_3_6():
    rows, cols = nav_region((10, 10))
    assert (rows.start, rows.stop, cols.start, cols.stop) == (6, 10, 3, 8)  # y 6..9, x 3..7
    rows, cols = nav_region((480, 640))
    assert (rows.start, rows.stop, cols.start, cols.stop) == (288, 480, 192, 449)


def test_nav_region_empty_is_an_error():
    with pytest.raises(InputError, match="empty"):
        nav_region((2, 10))  # rows with y >= 1.2: none


@given(st.integers(3, 300), st.integers(2, 300))
def test_nav_region_bounds_property(h, w):
    rows, cols = nav_region((h, w))
    xs, ys = np.arange(w)[cols], np.arange(h)[rows]
    assert len(xs) and len(ys)
    assert np.all((xs >= 0.3 * w - 1e-9) & (xs <= 0.7 * w + 1e-9))
    assert np.all((ys >= 0.6 * h - 1e-9) & (ys <= h))
    outside = np.setdiff1d(np.arange(w), xs)
    assert not np.any((outside >= 0.3 * w) & (outside <= 0.7 * w))


def test_density_is_eq_3_7():
    L = np.zeros((10, 10), np.float32)
    L[6:, 3:8] = 0.25  # exactly R_nav
    L[0, 0] = 1.0  # outside R_nav: ignored
    L[9, 7] = 1.0  # inside: one of 20 pixels
    assert obstacle_density(L) == pytest.approx((19 * 0.25 + 1.0) / 20)


@pytest.mark.parametrize("rho,sigma,label", [
    (0.39, 0.0, SAFE_FORWARD), (0.39, 0.3499, SAFE_FORWARD),
    (0.39, 0.35, CAUTION_FORWARD), (0.0, 0.9, CAUTION_FORWARD),
    (0.4, 0.0, STOP_TURN), (0.9, 0.9, STOP_TURN),
    (float("nan"), 0.0, STOP_TURN),
])
def test_each_branch_of_eq_3_8(rho, sigma, label):
    assert classify(rho, sigma) == label


@pytest.mark.parametrize("value,sigma,action", [(0.2, 0.1, Action.FORWARD), (0.2, 0.5, Action.CAUTION),
                                                (0.6, 0.1, Action.STOP)])
def test_decision_mapping(value, sigma, action):
    L = np.full((48, 64), value, np.float32)
    fp = decide_forward(L, np.full((48, 64), sigma, np.float32))
    assert fp.decision.action == action and fp.decision.rule == "forward_path"
    assert fp.rho == pytest.approx(value) and fp.sigma_avg == pytest.approx(sigma)
    assert fp.label in fp.decision.reasons[0]


def test_thresholds_are_configurable_and_sigma_is_averaged_over_r_nav():
    L = np.full((10, 10), 0.45, np.float32)
    assert decide_forward(L).label == STOP_TURN
    assert decide_forward(L, tau_nav=0.5).label == SAFE_FORWARD
    sigma = np.ones((10, 10), np.float32)
    sigma[6:, 3:8] = 0.1  # only R_nav counts
    assert decide_forward(L, sigma, tau_nav=0.5).sigma_avg == pytest.approx(0.1)
    assert decide_forward(L, sigma, tau_nav=0.5, tau_conf=0.05).label == CAUTION_FORWARD


def test_seed_defaults_stop_when_all_depth_is_confident():
    """Documented consequence of Alg. 3's clip: L >= 0.4 = tau_nav wherever depth is trusted."""
    near = np.zeros((40, 40), np.float32)  # everything far
    fused = fuse(near, np.zeros_like(near), np.zeros_like(near))
    assert decide_forward(fused.obstacle_map).label == STOP_TURN
    rescaled = fuse(near, np.zeros_like(near), np.zeros_like(near), clip_mode="rescale")
    assert decide_forward(rescaled.obstacle_map).label == SAFE_FORWARD
