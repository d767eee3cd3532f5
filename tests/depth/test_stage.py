"""FastDepth through the pipeline on fixture images, fusion stage wiring, and depth quality on shared GT."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from clearway.config import load_config
from clearway.depth.stage import build, build_fusion
from clearway.errors import ConfigError
from clearway.pipeline import FunctionStage, Pipeline
from clearway.types import Decision, Detections, Frame

from support.paths import shared_path


def kitti_detections(label_file) -> Detections:
    """The KITTI 2D label boxes of a frame, used as a detector's output."""
    rows = [line.split() for line in label_file.read_text().splitlines() if line and not line.startswith("DontCare")]
    names = {0: "car", 1: "person", 2: "other"}
    cls = [0 if r[0] in ("Car", "Van", "Truck") else 1 if r[0] in ("Pedestrian", "Cyclist") else 2 for r in rows]
    return Detections(np.array([[float(v) for v in r[4:8]] for r in rows]), np.ones(len(rows)), cls, names)


@pytest.fixture(scope="module")
def config():
    model = shared_path("models", "fast_depth_224.tflite")
    return load_config(overrides={"depth": {"enabled": True, "model": str(model), "threads": 1, "passes": 2},
                                  "fusion": {"enabled": True}})


def test_builders_follow_the_config(config):
    assert build(load_config()) is None and build_fusion(load_config()) is None
    with pytest.raises(ConfigError, match="depth.model"):
        build(load_config(overrides={"depth": {"enabled": True}}))
    with pytest.raises(ConfigError, match="clip_low"):
        build_fusion(load_config(overrides={"fusion": {"enabled": True, "clip_low": 0.9}}))


@pytest.mark.parametrize("frame_id", ["000001", "000005"])
def test_fastdepth_and_fusion_in_the_pipeline_on_kitti(config, frame_id):
    root = shared_path("data", "depth", "kitti_object")
    image = cv2.imread(str(root / "image_2" / f"{frame_id}.png"))
    dets = kitti_detections(root / "label_2" / f"{frame_id}.txt")

    def detector(result):
        result.detections = dets

    pipe = Pipeline(perception=[FunctionStage("detector", detector), build(config)], mapping=[build_fusion(config)])
    with pipe:
        result = pipe.process(Frame(image, index=3))
    assert result.ok, result.errors
    h, w = image.shape[:2]
    assert result.depth.shape == (h, w) and result.depth.metric_m.shape == (h, w)
    assert result.depth.uncertainty.max() > 0  # two TTA passes
    L = result.obstacle_map
    assert L.shape == (h, w) and L.dtype == np.float32 and 0 <= L.min() and L.max() <= 1
    prop = result.proposals["forward_path"]
    assert isinstance(prop, Decision) and prop.rule == "forward_path"
    assert {"depth", "depth.preprocess", "depth.inference", "depth.uncertainty", "depth.postprocess",
            "fusion", "fusion.fuse", "fusion.decide"} <= set(result.timings)
    json.dumps(result.to_dict())  # extras stay JSON-serialisable
    fp = result.extras["forward_path"]
    assert fp["label"] in ("SAFE_FORWARD", "CAUTION_FORWARD", "STOP_TURN") and 0 <= fp["rho"] <= 1
    conf = result.depth.uncertainty < config.fusion.tau_u
    assert conf.mean() > 0.5  # most of the frame is confident under TTA
    assert fp["confident"] == pytest.approx(conf.mean(), abs=1e-3)


def test_fusion_without_detections_is_a_clear_stage_error(config):
    image = cv2.imread(str(shared_path("data", "depth", "tum_rgbd", "TUM_color.png")))
    with Pipeline(perception=[build(config)], mapping=[build_fusion(config)]) as pipe:
        result = pipe.process(Frame(image))
    assert result.depth is not None and result.obstacle_map is None
    assert [e.stage for e in result.errors] == ["fusion"] and "needs detections" in result.errors[0].message


def test_fastdepth_quality_on_shared_gt():
    """FastDepth (trained on NYU) orders indoor depth well and is worse outdoors (see docs/depth.md), scored
    by ``clearway eval depth`` (eval.runners.eval_depth: the shared readers and clearway.metrics.depth)."""
    from clearway.depth import load_depth_estimator
    from clearway.eval.runners import eval_depth

    est = load_depth_estimator(shared_path("models", "fast_depth_224.tflite"), threads=2)
    r = eval_depth(shared_path("data", "depth"), est, progress=False, include_unregistered=True)
    scores = {i["name"]: i for i in r.items}
    nyu, tum = scores["nyu_raw/NYU"], scores["tum_rgbd/TUM"]
    assert nyu["delta1"] > 0.8 and tum["delta1"] > 0.8 and nyu["spearman"] > 0.6 and tum["spearman"] > 0.3
    outdoor = [m for k, m in scores.items() if k.startswith("kitti_object/")]
    assert len(outdoor) == 7 and r.metrics["groups"]["outdoor"]["images"] == 7
    assert np.mean([m["delta1"] for m in outdoor]) < min(nyu["delta1"], tum["delta1"])
    # the numbers of docs/depth.md (median scaling): NYU AbsRel 0.102, outdoor mean delta1 0.348
    assert nyu["abs_rel"] == pytest.approx(0.102, abs=2e-3)
    assert r.metrics["groups"]["outdoor"]["delta1"] == pytest.approx(0.348, abs=5e-3)


