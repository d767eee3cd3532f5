"""Depth backends: specs, pre/post-processing and output conventions, uncertainty, bad models.

MiDaS / Depth Anything weights are not available here, so tiny ONNX graphs with the same
input/output signatures are built with ``onnx.helper``: they output the (normalised) red
channel, so the raw output tells exactly what preprocessing the estimator applied.
"""

from __future__ import annotations

import numpy as np
import pytest

from clearway.depth import load_depth_estimator
from clearway.depth.estimator import UNKNOWN_SIGMA
from clearway.depth.normalise import CONSTANT_NEARNESS, UNKNOWN_NEARNESS
from clearway.depth.specs import IMAGENET_MEAN, IMAGENET_STD, get_spec, recognise_spec
from clearway.depth.uncertainty import TTAParams, apply_tta, dropout_nodes, invert_tta, mc_statistics, tta_schedule
from clearway.errors import ConfigError, InputError, ModelError

from support.paths import shared_path

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper  # noqa: E402


def red_channel_graph(path, in_shape, out_shape, *, nchw=True, post=None, dropout=None, pool=False):
    """ONNX graph: take the R channel (index 0 of an RGB tensor), optional op, reshape to ``out_shape``."""
    axis = 1 if nchw else 3
    nodes = [helper.make_node("Gather", ["x", "idx"], ["r"], axis=axis)]
    inits = [helper.make_tensor("idx", TensorProto.INT64, [1], [0]),
             helper.make_tensor("shape", TensorProto.INT64, [len(out_shape)], list(out_shape))]
    cur = "r"
    if not nchw:  # [1,H,W,1] -> [1,1,H,W] for the optional ops
        nodes.append(helper.make_node("Transpose", [cur], ["rt"], perm=[0, 3, 1, 2]))
        cur = "rt"
    if pool:
        nodes.append(helper.make_node("AveragePool", [cur], ["p"], kernel_shape=[2, 2], strides=[2, 2]))
        cur = "p"
    if post == "sqrt":
        nodes.append(helper.make_node("Sqrt", [cur], ["s"]))
        cur = "s"
    if dropout is not None:
        inits.append(helper.make_tensor("ratio", TensorProto.FLOAT, [], [dropout]))
        nodes.append(helper.make_node("Dropout", [cur, "ratio"], ["d"]))
        cur = "d"
    nodes.append(helper.make_node("Reshape", [cur, "shape"], ["y"]))
    graph = helper.make_graph(nodes, "tiny_depth", [helper.make_tensor_value_info("x", TensorProto.FLOAT, in_shape)],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, out_shape)], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def bgr(h=120, w=160, r=200, g=20, b=10):
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = b, g, r
    return img


def red_ramp(h=120, w=160, lo=60, hi=250):
    img = bgr(h, w)
    img[..., 2] = np.linspace(lo, hi, w).astype(np.uint8)[None, :]
    return img


# --------------------------------------------------------------------------- specs & preprocessing


@pytest.mark.parametrize("name,size", [("midas_v21_small_256.onnx", 256), ("depth_anything_v2_vits.onnx", 518),
                                       ("depth_anything_v2_vits_392.onnx", 392)])
def test_imagenet_models_see_normalised_rgb(tmp_path, name, size):
    path = red_channel_graph(tmp_path / name, [1, 3, size, size], [1, size, size])
    est = load_depth_estimator(path)
    assert est.spec.output == "inverse_depth" and est.input_hw == (size, size) and est.layout == "nchw"
    raw = est.infer(est.preprocess(bgr(r=200)))
    expect = (200 / 255 - IMAGENET_MEAN[0]) / IMAGENET_STD[0]  # R channel of a BGR frame, ImageNet-normalised
    np.testing.assert_allclose(raw, expect, atol=1e-5)


def test_inverse_depth_output_grows_with_nearness(tmp_path):
    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256]))
    d = est.estimate(red_ramp())
    assert d.shape == (120, 160) and d.metric_m is None and d.source == "midas_small"
    row = d.nearness[60]
    # the range is the model's 256-wide output; resized to 160 the edge pixels come within 0.5 % of it
    assert row[-1] == pytest.approx(1.0, abs=5e-3) and row[0] == pytest.approx(0.0, abs=5e-3)
    assert np.all(np.diff(row[5:-5]) > 0)  # larger inverse depth (more red) = nearer
    assert np.all(d.uncertainty == 0)


def test_depth_output_is_inverted_and_metres_kept(tmp_path):
    """A FastDepth-signature ONNX graph (NCHW 224, output [1,1,224,224] grows with distance)."""
    est = load_depth_estimator(red_channel_graph(tmp_path / "fast_depth.onnx", [1, 3, 224, 224], [1, 1, 224, 224]))
    assert est.spec.name == "fastdepth" and est.layout == "nchw"
    img = red_ramp()
    d = est.estimate(img)
    row = d.nearness[60]
    assert row[0] == pytest.approx(1.0, abs=0.01) and row[-1] == pytest.approx(0.0, abs=0.01)
    assert np.all(np.diff(row[5:-5]) < 0)  # more red = farther = less near
    # metric output: the model's metres (here R/255) resized back to the frame
    np.testing.assert_allclose(d.metric_m[60, 80], img[60, 80, 2] / 255, atol=0.01)


def test_spec_recognition_from_signature_and_config():
    assert recognise_spec([1, 224, 224, 3]).name == "fastdepth"
    assert recognise_spec([1, 3, 256, 256], "model.onnx").name == "midas_small"
    assert recognise_spec([1, 3, 392, 392], "x.onnx").name == "depth_anything_v2_small"
    assert recognise_spec([1, 3, 300, 300], "x.onnx", explicit="midas").name == "midas_small"
    with pytest.raises(ModelError, match="depth.spec"):
        recognise_spec([1, 3, 300, 300], "mystery.onnx")
    with pytest.raises(ConfigError, match="unknown depth model spec"):
        get_spec("zoedepth")


def test_input_size_that_contradicts_the_spec_is_refused(tmp_path):
    path = red_channel_graph(tmp_path / "x.onnx", [1, 3, 300, 300], [1, 300, 300])
    with pytest.raises(ModelError, match="does not match the midas_small spec"):
        load_depth_estimator(path, spec="midas_small")


def test_output_shape_that_contradicts_the_spec_is_refused(tmp_path):
    path = red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 128, 128], pool=True)
    est = load_depth_estimator(path)
    with pytest.raises(ModelError, match=r"output shape \[1, 128, 128\] does not match the midas_small spec"):
        est.estimate(bgr())


# --------------------------------------------------------------------------- bad outputs


def test_nan_output_pixels_are_unknown_near_and_uncertain(tmp_path):
    # sqrt of the ImageNet-normalised red channel: NaN where R/255 < 0.485
    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256],
                                                 post="sqrt"))
    img = red_ramp(lo=150, hi=250)
    img[:, :60, 2] = 20
    d = est.estimate(img)
    assert np.all(d.nearness[:, :50] == UNKNOWN_NEARNESS) and np.all(d.uncertainty[:, :50] == UNKNOWN_SIGMA)
    assert d.nearness[60, -10] > d.nearness[60, 75] + 0.3 and d.nearness.max() == 1.0
    assert np.all(d.uncertainty[:, 70:] == 0)


def test_all_nan_output_is_a_clear_error(tmp_path):
    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256],
                                                 post="sqrt"))
    with pytest.raises(InputError, match="no finite depth"):
        est.estimate(bgr(r=10))


def test_constant_output_gives_the_documented_neutral_map(tmp_path):
    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256]))
    d = est.estimate(bgr(r=128))
    assert np.all(d.nearness == CONSTANT_NEARNESS)


def test_bad_frames_are_refused(tmp_path):
    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256]))
    with pytest.raises(InputError):
        est.estimate(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(InputError):
        est.estimate(None)
    assert est.estimate(np.full((50, 60), 100, np.uint8)).shape == (50, 60)  # grayscale is fine


# --------------------------------------------------------------------------- uncertainty


def test_mc_statistics_is_alg1_unbiased():
    samples = [np.array([[1.0, 2.0]]), np.array([[3.0, 2.0]]), np.array([[5.0, 2.0]])]
    mu, sigma = mc_statistics(samples)
    np.testing.assert_allclose(mu, [[3.0, 2.0]])
    np.testing.assert_allclose(sigma, [[np.sqrt(((1 - 3) ** 2 + 0 + (5 - 3) ** 2) / (3 - 1)), 0.0]])
    mu1, s1 = mc_statistics(samples[:1])
    assert np.all(s1 == 0) and np.all(mu1 == samples[0])


def test_sigma_grows_with_perturbation():
    rng = np.random.default_rng(0)
    base = rng.random((20, 20)).astype(np.float32)
    sig = [mc_statistics([base + rng.normal(0, s, base.shape) for _ in range(5)])[1].mean() for s in (0, 0.01, 0.1)]
    assert sig[0] < 1e-6 < sig[1] < sig[2]


def test_true_mc_dropout_graph(tmp_path):
    path = red_channel_graph(tmp_path / "midas_small_dropout.onnx", [1, 3, 256, 256], [1, 256, 256], dropout=0.3)
    assert dropout_nodes(path) == 1
    det = load_depth_estimator(path, passes=1)  # one deterministic pass: dropout off, sigma 0
    a, b = det.estimate(red_ramp()), det.estimate(red_ramp())
    assert np.all(a.uncertainty == 0) and np.array_equal(a.nearness, b.nearness)
    mc = load_depth_estimator(path, passes=4)
    assert mc.uncertainty == "mc_dropout"
    low = load_depth_estimator(path, passes=4, dropout_ratio=0.05).estimate(red_ramp()).uncertainty.mean()
    high = mc.estimate(red_ramp()).uncertainty.mean()
    assert 0 < low < high  # more dropout, more spread
    mc.close()


def test_mc_dropout_on_a_graph_without_dropout_is_refused(tmp_path):
    path = red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256])
    assert load_depth_estimator(path, passes=3).uncertainty == "tta"
    with pytest.raises(ModelError, match="no Dropout"):
        load_depth_estimator(path, passes=3, uncertainty="mc_dropout")


# --------------------------------------------------------------------------- real FastDepth (TFLite int8)


@pytest.fixture(scope="module")
def fastdepth():
    return load_depth_estimator(shared_path("models", "fast_depth_224.tflite"), threads=2)


def test_fastdepth_on_tum_keeps_metres(fastdepth):
    import cv2

    img = cv2.imread(str(shared_path("data", "depth", "tum_rgbd", "TUM_color.png")))
    timings: dict[str, float] = {}
    d = fastdepth.estimate(img, timings)
    assert d.shape == img.shape[:2] and d.source == "fastdepth"
    assert 0.3 < np.nanmin(d.metric_m) < np.nanmax(d.metric_m) < 18.3  # output range 0-18.3 m
    assert np.all(d.uncertainty == 0) and d.nearness.min() == 0 and d.nearness.max() == 1
    assert {"depth.preprocess", "depth.inference", "depth.uncertainty", "depth.postprocess"} <= set(timings)


def test_fastdepth_tta_uncertainty(fastdepth):
    import cv2

    img = cv2.imread(str(shared_path("data", "depth", "tum_rgbd", "TUM_color.png")))
    tta = load_depth_estimator(shared_path("models", "fast_depth_224.tflite"), threads=2, passes=3)
    assert tta.uncertainty == "tta"
    d1, d3 = fastdepth.estimate(img), tta.estimate(img)
    assert d1.uncertainty.max() == 0 and d3.uncertainty.mean() > 0
    assert np.abs(d3.nearness - d1.nearness).mean() < 0.1  # the mean of passes stays close to one pass


@pytest.mark.parametrize("params", [TTAParams(flip=True), TTAParams(scale=0.9), TTAParams(flip=True, scale=0.93)])
def test_tta_outputs_are_mapped_back_onto_the_input_pixels(params):
    """An identity 'model' (output = red channel): undoing the augmentation gives the input back."""
    yy, xx = np.mgrid[0:224, 0:224].astype(np.float32)
    img = np.stack([xx / 223, yy / 223, np.zeros_like(xx)], axis=2)  # smooth, asymmetric
    back = invert_tta(apply_tta(img, params)[..., 0], params)
    assert back.shape == (224, 224)
    assert np.abs(back - img[..., 0])[4:-4, 4:-4].max() < 0.01


def test_tta_schedule_is_reproducible_and_starts_with_the_plain_input():
    a, b = tta_schedule(5, seed=3), tta_schedule(5, seed=3)
    assert a == b and a[0].identity and a[1].flip and not a[2].flip and a[2].scale < 1.0
    assert all(0.9 <= p.scale <= 1.0 and 0.9 <= p.gain <= 1.1 and abs(p.bias) <= 0.05 for p in a)


# --------------------------------------------------------------------------- fast paths


def _walk_frame():
    import cv2

    cap = cv2.VideoCapture(str(shared_path("data", "video", "shakib75bd_test_video2.mp4")))
    ok, img = cap.read()
    cap.release()
    assert ok
    return cv2.resize(img, (640, 360), interpolation=cv2.INTER_AREA)


def test_fastdepth_pixels_go_in_as_stored_values_exactly(fastdepth):
    """FastDepth's uint8 input (scale 1/255, zero point 0) is the pixels themselves: bit-identical outputs."""
    small = fastdepth.network_image(_walk_frame())
    assert fastdepth.pixels is not None and fastdepth.pixels.kind == "identity"
    np.testing.assert_array_equal(fastdepth.infer_pixels(small), fastdepth.infer(fastdepth.preprocess(_walk_frame())))


def test_imagenet_normalised_inputs_keep_the_general_path(tmp_path):
    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256]))
    assert est.pixels is None  # a float input: nothing to shortcut


@pytest.mark.parametrize("method", ["percentile", "minmax"])
def test_post_processing_runs_at_model_resolution(method):
    """Range and nearness come from the 224x224 output, and the finished map is resized once; the
    metres are the model's map resized as before. Against the frame-resolution chain (the seeds' order:
    resize, then normalise) nearness moves by at most a few hundredths on average."""
    import cv2

    from clearway.depth import normalise as nz

    est = load_depth_estimator(shared_path("models", "fast_depth_224.tflite"), threads=2, normalise=method)
    for img in (_walk_frame(), cv2.imread(str(shared_path("data", "depth", "kitti_object", "image_2", "000001.png")))):
        hw = img.shape[:2]
        d = est.estimate(img)
        raw = est.infer(est.preprocess(img))
        inv = nz.to_inverse(raw, "depth")
        expect = np.clip(nz.resize_map(nz.scale_range(inv, *nz.value_range(inv, method)), hw), 0, 1)
        np.testing.assert_allclose(d.nearness, expect, atol=1e-6)
        before = nz.to_nearness(raw, "depth", hw, method).nearness  # frame-resolution statistics
        assert np.abs(d.nearness - before).mean() < 0.07
        metric = nz.resize_map(raw, hw, "bilinear")  # a blend of neighbours: within the model's range
        assert raw.min() > 0 and raw.min() <= np.nanmin(d.metric_m) and np.nanmax(d.metric_m) <= raw.max()
        np.testing.assert_allclose(d.metric_m, metric, rtol=1e-6)
        assert d.uncertainty.shape == hw and not d.uncertainty.any()


def test_fastdepth_input_is_the_bilinear_resize_it_was_trained_near(fastdepth):
    """FastDepth saw nearest-neighbour resizes in training (dwofk/fast-depth), so its spec asks for
    the cheap bilinear downscale; a spec without that keeps the box filter (INTER_AREA)."""
    import cv2

    img = _walk_frame()
    assert fastdepth.spec.downscale == "linear"
    expect = cv2.cvtColor(cv2.resize(img, (224, 224), interpolation=cv2.INTER_LINEAR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(fastdepth.network_image(img), expect)


def test_other_depth_specs_keep_the_box_filter_downscale(tmp_path):
    import cv2

    est = load_depth_estimator(red_channel_graph(tmp_path / "midas_small.onnx", [1, 3, 256, 256], [1, 256, 256]))
    img = _walk_frame()
    assert est.spec.downscale == "area"
    expect = cv2.cvtColor(cv2.resize(img, (256, 256), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(est.network_image(img), expect)
    small = img[:100, :100]  # smaller than the network: upscaled bilinearly
    expect = cv2.cvtColor(cv2.resize(small, (256, 256), interpolation=cv2.INTER_LINEAR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(est.network_image(small), expect)


def test_metres_with_unknown_pixels_stay_nan_and_positive(fastdepth, monkeypatch):
    """NaN model pixels stay unknown (NaN) in the frame-sized metres and never leak into the clip."""
    raw = fastdepth.infer_pixels(fastdepth.network_image(_walk_frame())).copy()
    raw[:20, :30] = np.nan
    raw[200:, 200:] = 0.0  # the int8 model's "as near as it can say": not a metric depth
    monkeypatch.setattr(fastdepth, "passes_raw", lambda small, timings=None: [raw])
    d = fastdepth.estimate(_walk_frame())
    assert np.isnan(d.metric_m[:20, :60]).all() and np.isfinite(d.metric_m[100:200, 100:300]).all()
    assert np.nanmin(d.metric_m) > 0 and np.isfinite(d.nearness).all()
    assert 0.0 <= d.nearness.min() and d.nearness.max() <= 1.0 and (d.uncertainty[:20, :60] == 1.0).all()
