"""Stereo quality: defaults against plain SGBM, range warnings, LR/WLS, learned backends, distance sigma."""

import logging

import cv2
import numpy as np
import pytest

from clearway.config import StereoConfig, load_config
from clearway.errors import InputError, ModelError
from clearway.eval import runners
from clearway.stereo.disparity import StereoMatcher, compute_disparity, disparity_range
from clearway.stereo.distance import box_disparity_spread, depth_sigma
from clearway.stereo.learned import LearnedMatcher
from clearway.stereo.stage import build_disparity
from clearway.types import Disparity, Frame, FrameResult

from support.paths import shared_path
from support.stereo_synth import shifted_pair, texture

GEOM = (500.0, 0.1)


# --------------------------------------------------------------------------- defaults vs plain SGBM


def test_default_eval_beats_plain_sgbm_on_every_dev_pair():
    """Default settings, no flags: bad-2 (GT pixels with a valid prediction) at or below the plain OpenCV
    SGBM reference computed in the same run, and below 10 %, on every development pair; counting holes
    as bad too it stays within 2 points of the reference (it gives up few correct pixels for that)."""
    r = runners.eval_stereo(shared_path("data", "stereo"), StereoConfig(), progress=False, baseline=True)
    assert r.metrics["pairs"] == 9
    for i in r.items:
        assert i["bad2"] <= i["baseline_bad2"], i
        assert i["bad2"] < 0.10, i
        assert i["bad2_all"] <= i["baseline_bad2_all"] + 0.02, i
    assert any("plain cv2.StereoSGBM" in n for n in r.notes)


def test_range_from_calibration_or_nearest_distance():
    cfg = StereoConfig()
    assert disparity_range(cfg, 1038.0, 0.176, 53.3, ndisp=73) == 80  # Middlebury ndisp
    # KITTI at full size: f*B = 384.4 px*m, nearest distance of interest 2 m -> 192.2 px -> 208
    assert disparity_range(cfg.model_copy(update={"min_distance_m": 2.0}), 721.5, 0.5327, 0.0) == 208
    assert disparity_range(cfg, 381.4, 0.12) == 96  # the demo camera, default 0.5 m: 91.5 px -> 96
    assert disparity_range(cfg.model_copy(update={"min_distance_m": 3.0}), 721.5 * 640 / 1242, 0.5327) == 80
    assert disparity_range(cfg.model_copy(update={"num_disparities": 48}), 721.5, 0.5327) == 48
    assert disparity_range(cfg.model_copy(update={"min_distance_m": 0.01}), 721.5, 0.5327) == 256  # capped


def test_eval_warns_when_ground_truth_exceeds_the_range(caplog):
    data = shared_path("data", "stereo", "kitti_object_000107")
    with caplog.at_level(logging.WARNING, logger="clearway.eval"):
        r = runners.eval_stereo(data, StereoConfig(num_disparities=64), progress=False)
    item = r.items[0]
    assert item["num_disparities"] == 64 and "reaches" in item["range_warning"]
    assert any("only 64 disparities" in n for n in r.notes)
    assert "only 64 disparities" in caplog.text
    ok = runners.eval_stereo(data, StereoConfig(), progress=False)  # auto: 0.5 m -> 769 px, capped at 256
    assert "range_warning" not in ok.items[0]


def test_stage_warns_when_the_scene_is_nearer_than_the_range(caplog):
    d = np.full((120, 240), 6.0, np.float32)
    d[:, 120:] = 30.0  # the right half is nearer than 16 disparities reach
    left, right = shifted_pair(d, seed=3)
    cfg = load_config(overrides={"stereo": {"enabled": True, "focal_px": 500.0, "baseline_m": 0.1,
                                            "num_disparities": 16, "check_rectified": False}})
    stage = build_disparity(cfg)
    r = FrameResult(Frame(left, right=right))
    with caplog.at_level(logging.WARNING, logger="clearway.stereo"):
        stage(r)
    assert "nearer than" in r.extras["stereo_range_warning"] and "num_disparities" in caplog.text
    far = FrameResult(Frame(*shifted_pair(np.full((120, 240), 6.0, np.float32), seed=3)[:1],
                            right=shifted_pair(np.full((120, 240), 6.0, np.float32), seed=3)[1]))
    build_disparity(cfg)(far)
    assert "stereo_range_warning" not in far.extras


# --------------------------------------------------------------------------- LR check, WLS, margin


def _occlusion_scene():
    d = np.full((120, 240), 8.0, np.float32)
    d[30:90, 120:180] = 24.0  # a near square: the background just left of it is hidden from the right camera
    left, right = shifted_pair(d, seed=5)
    occluded = np.zeros_like(d, bool)
    occluded[30:90, 120 - 16:120] = True
    return d, left, right, occluded


def test_lr_check_removes_occlusions_on_known_disparity():
    d, left, right, occl = _occlusion_scene()
    plain = StereoMatcher(*GEOM, config=StereoConfig(num_disparities=32, lr_check=False)).raw(left, right)
    lr = StereoMatcher(*GEOM, config=StereoConfig(num_disparities=32)).raw(left, right)
    assert lr[1][occl].mean() < 0.6 * plain[1][occl].mean()  # the occluded matches SGBM kept are mostly rejected
    bad_lr = lr[1] & (np.abs(lr[0] - d) > 2)
    assert bad_lr.mean() < 0.01 and lr[1][~occl].mean() > 0.85


def test_wls_confidence_never_invents_depth_in_occlusions():
    d, left, right, occl = _occlusion_scene()
    wls = StereoMatcher(*GEOM, config=StereoConfig(num_disparities=32, wls=True)).raw(left, right)
    assert wls[1][occl].mean() < 0.3  # low WLS confidence there: no depth
    good = wls[1] & ~occl
    assert good.mean() > 0.6 and np.median(np.abs(wls[0][good] - d[good])) < 0.5
    loose = StereoMatcher(*GEOM, config=StereoConfig(num_disparities=32, wls=True, wls_min_confidence=0.0))
    assert loose.raw(left, right)[1].sum() >= wls[1].sum()


def test_subpixel_disparities_on_a_fractional_shift():
    for dv in (10.25, 12.7):
        d = np.full((120, 240), dv, np.float32)
        left, right = shifted_pair(d, seed=8)
        disp = compute_disparity(left, right, GEOM, StereoConfig(num_disparities=32))
        err = np.abs(disp.values - d)[disp.valid]
        assert disp.coverage > 0.85 and np.median(err) < 0.2  # 1/16 px output, not integer steps


# --------------------------------------------------------------------------- learned backends


def _onnx_model(path, kind, h=None, w=None, value=10.0):
    """A tiny graph with the signature of HITNet (input:0 [1,2,H,W] -> [1,H,W,1]) or AnyNet
    (left, right [1,3,h,w] -> disp [1,1,h,w]): the disparity is ``value`` everywhere."""
    import onnx
    from onnx import TensorProto, helper

    if kind == "hitnet":
        x = helper.make_tensor_value_info("input:0", TensorProto.FLOAT, [1, 2, "H", "W"])
        y = helper.make_tensor_value_info("disparity", TensorProto.FLOAT, [1, "H", "W", 1])
        nodes = [helper.make_node("Slice", ["input:0", "s0", "s1", "ax"], ["c0"]),
                 helper.make_node("Mul", ["c0", "zero"], ["z"]),
                 helper.make_node("Add", ["z", "val"], ["v"]),
                 helper.make_node("Transpose", ["v"], ["disparity"], perm=[0, 2, 3, 1])]
        inits = [helper.make_tensor("s0", TensorProto.INT64, [1], [0]), helper.make_tensor("s1", TensorProto.INT64,
                                                                                            [1], [1]),
                 helper.make_tensor("ax", TensorProto.INT64, [1], [1])]
        inputs = [x]
    else:
        inputs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, h, w]) for n in ("left", "right")]
        y = helper.make_tensor_value_info("disp", TensorProto.FLOAT, [1, 1, h, w])
        nodes = [helper.make_node("ReduceMean", ["left"], ["m"], axes=[1], keepdims=1),
                 helper.make_node("Mul", ["m", "zero"], ["z"]),
                 helper.make_node("Add", ["z", "val"], ["disp"])]
        inits = []
    inits += [helper.make_tensor("zero", TensorProto.FLOAT, [], [0.0]),
              helper.make_tensor("val", TensorProto.FLOAT, [], [value])]
    graph = helper.make_graph(nodes, kind, inputs, [y], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13 if kind == "hitnet" else 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def test_generated_hitnet_graph_padding_and_scale(tmp_path):
    model = _onnx_model(tmp_path / "hit.onnx", "hitnet", value=10.0)
    left = texture(100, 150)
    right = np.roll(left, -10, axis=1)
    m = LearnedMatcher(*GEOM, config=StereoConfig(method="hitnet", model=str(model), learned_validity="none"))
    disp = m.compute(left, right)
    assert disp.values.shape == (100, 150)  # padded to 128x192 for the net, cropped back
    assert np.allclose(disp.values[disp.valid], 10.0)
    assert not disp.valid[:, :10].any() and disp.valid[:, 10:].all()  # x - d < 0 lies outside the right image
    # the net runs at half size: its 10 px are 20 px at the input resolution
    half = LearnedMatcher(*GEOM, config=StereoConfig(method="hitnet", model=str(model), learned_validity="none",
                                                     learned_max_side=75)).compute(left, right)
    assert np.allclose(half.values[half.valid], 20.0)
    # photometric validity: right = left shifted by 10 px, so the 10 px answer is consistent
    photo = LearnedMatcher(*GEOM, config=StereoConfig(method="hitnet", model=str(model))).compute(left, right)
    assert photo.valid[:, 14:-4].mean() > 0.95
    noise = np.random.default_rng(1).integers(0, 256, (100, 150), dtype=np.uint8)
    wrong = LearnedMatcher(*GEOM, config=StereoConfig(method="hitnet", model=str(model))).compute(
        noise, np.roll(noise, -3, axis=1), allow_empty=True)
    assert wrong.valid.mean() < 0.05  # the answer does not explain the images: no depth


def test_generated_anynet_graph_fixed_size(tmp_path):
    model = _onnx_model(tmp_path / "any.onnx", "anynet", 64, 128, value=6.0)
    left = texture(100, 256)
    m = LearnedMatcher(*GEOM, config=StereoConfig(method="anynet", model=str(model), learned_validity="none"))
    disp = m.compute(left, left)
    assert disp.values.shape == (100, 256)
    # 100x256 fits 64x128 at scale 0.5: 6 px there are 12 px here
    assert np.allclose(disp.values[disp.valid], 12.0)


def test_learned_backend_bad_inputs(tmp_path):
    model = _onnx_model(tmp_path / "hit.onnx", "hitnet")
    m = LearnedMatcher(*GEOM, config=StereoConfig(method="hitnet", model=str(model)))
    with pytest.raises(InputError, match="differ in size"):
        m.compute(texture(100, 120), texture(100, 128))
    with pytest.raises(ModelError, match="look like hitnet"):
        LearnedMatcher(*GEOM, config=StereoConfig(method="anynet", model=str(model)))
    with pytest.raises(ModelError, match="not found"):
        LearnedMatcher(*GEOM, config=StereoConfig(method="hitnet", model=str(tmp_path / "missing.onnx")))


def test_hitnet_on_shared_models_meets_the_issue_targets():
    shared_path("models", "hitnet_eth3d_nchw_dynamic.onnx")
    cfg = StereoConfig(method="hitnet")
    for sub, limit in (("drivingstereo", 0.05), ("middlebury2014_Q", 0.08)):
        r = runners.eval_stereo(shared_path("data", "stereo", sub), cfg, progress=False)
        for i in r.items:
            assert i["bad2"] <= limit and i["coverage"] > 0.9, i


def test_anynet_on_shared_models_drivingstereo():
    shared_path("models", "anynet_kitti2015_spn_400x896.onnx")
    r = runners.eval_stereo(shared_path("data", "stereo", "drivingstereo"), StereoConfig(method="anynet"),
                            progress=False)
    for i in r.items:
        assert i["bad2"] <= 0.09 and i["coverage"] > 0.9, i  # MODELS.md: 4.9 / 8.5 % (holes counted as bad)


def test_stage_runs_a_learned_backend():
    shared_path("models", "hitnet_eth3d_nchw_dynamic.onnx")
    base = shared_path("data", "stereo", "middlebury2014_Q", "Recycle")
    left, right = cv2.imread(str(base / "im0.png")), cv2.imread(str(base / "im1.png"))
    small = [cv2.resize(im, (360, 243), interpolation=cv2.INTER_AREA) for im in (left, right)]
    cfg = load_config(overrides={"stereo": {"enabled": True, "calibration": str(base / "calib.txt"),
                                            "method": "hitnet"}})
    r = FrameResult(Frame(small[0], right=small[1]))
    build_disparity(cfg)(r)
    assert "stereo.hitnet" in r.timings and r.disparity.coverage > 0.8
    assert r.disparity.focal_px == pytest.approx(746.775 * 360 / 720, rel=0.01)


# --------------------------------------------------------------------------- distance sigma


def test_depth_sigma_formula():
    # Z = 10 m, f = 500 px, B = 0.1 m: dZ/dd = Z^2/(f B) = 2 m/px; sigma_d 0.5 px -> 1 m
    assert depth_sigma(10.0, 0.5, 500.0, 0.1) == pytest.approx(1.0)
    assert np.isnan(depth_sigma(np.nan, 0.5, 500.0, 0.1))


def test_box_disparity_spread_is_robust():
    rng = np.random.default_rng(0)
    vals = (20.0 + rng.normal(0, 0.5, (100, 100))).astype(np.float32)
    vals[:5] = 80.0  # 5 % outliers do not inflate a robust spread
    disp = Disparity(vals, np.ones_like(vals, bool), 500.0, 0.1)
    s = box_disparity_spread(disp, np.array([[0, 0, 100, 100]]), 1.0)
    assert s[0] == pytest.approx(0.5, rel=0.15)
    flat = Disparity(np.full((10, 10), 5.0, np.float32), np.ones((10, 10), bool), 500.0, 0.1)
    assert box_disparity_spread(flat, np.array([[0, 0, 10, 10]]), 1.0)[0] == pytest.approx(1 / 16)
