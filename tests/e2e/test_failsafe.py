"""Every fault we can name ends in STOP; unknown distance is never far or safe.

Each test provokes one fault on the real pipeline and the shared data.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from clearway.cli.main import cli
from clearway.config import load_config
from clearway.errors import ConfigError
from clearway.pipeline import FunctionStage, Pipeline
from clearway.types import Action, DepthMap, Detections, Frame

from support.paths import shared_path

WALK = ("data", "video", "shakib75bd_test_video2.mp4")
KITTI = ("data", "stereo", "kitti_object_000107")


@pytest.fixture(autouse=True)
def _models(monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))


def walk(n: int, width: int = 640) -> list[np.ndarray]:
    from clearway.eval.faults import walk_frames

    return walk_frames(shared_path("data"), n, width)


def records(path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        r = json.loads(line)
        if r.get("kind", "frame") == "frame" and "decision" in r:
            out.append(r)
    return out


def invoke(*args):
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    return res


# --------------------------------------------------------------------------- blind camera


def test_black_frames_stop_with_camera_blocked(tmp_path):
    folder = tmp_path / "black"
    folder.mkdir()
    for i in range(5):
        cv2.imwrite(str(folder / f"{i}.png"), np.zeros((360, 640, 3), np.uint8))
    res = invoke("run", folder, "--preset", "desktop", "--jsonl", tmp_path / "o.jsonl", "--no-progress")
    assert res.exit_code == 0, res.output
    recs = records(tmp_path / "o.jsonl")
    assert len(recs) == 5
    assert all(r["decision"]["action"] == "stop" and r["decision"]["rule"] == "camera_blocked" for r in recs)
    assert all(r["extras"]["health"]["left"]["kind"] == "black" for r in recs)
    # the grid every output reads (video, UDP/serial, web) says blocked, not "0 cells occupied"
    assert all(np.all(np.array(r["grid"]["cells"]) == 1) for r in recs)
    assert all(not np.any(np.array(r["grid_raw"]["cells"])) for r in recs)  # what the black image gave
    assert "frame health: 5 of 5 frames unusable (black 5)" in res.output


def test_real_frames_then_covered_lens_stop_from_the_first_covered_frame():
    real = walk(10)
    with Pipeline.from_config(load_config(preset="desktop")) as pipe:
        before = [pipe(Frame(img, index=i, timestamp=i / 30)) for i, img in enumerate(real)]
        covered = [pipe(Frame(np.zeros_like(real[0]), index=10 + i, timestamp=(10 + i) / 30)) for i in range(3)]
    assert not any(r.decision.rule == "camera_blocked" for r in before)
    assert all(r.decision.action is Action.STOP and r.decision.rule == "camera_blocked" for r in covered)


def test_truncated_jpeg_is_flagged_not_guided_on(tmp_path):
    src = sorted(shared_path("data", "detection", "coco128_train2017_subset", "images").glob("*.jpg"))[0]
    data = src.read_bytes()
    (tmp_path / "t.jpg").write_bytes(data[: len(data) // 3])
    res = invoke("run", tmp_path / "t.jpg", "--preset", "desktop", "--jsonl", tmp_path / "o.jsonl",
                 "--no-progress")
    assert res.exit_code == 0, res.output
    (r,) = records(tmp_path / "o.jsonl")
    assert r["decision"]["rule"] == "camera_blocked"
    assert "truncated JPEG" in r["decision"]["reasons"][0]


def test_one_pixel_image_is_not_upscaled_into_guidance(tmp_path):
    cv2.imwrite(str(tmp_path / "one.png"), np.full((1, 1, 3), 128, np.uint8))
    res = invoke("run", tmp_path / "one.png", "--preset", "desktop", "--jsonl", tmp_path / "o.jsonl",
                 "--no-progress")
    assert res.exit_code == 0, res.output
    (r,) = records(tmp_path / "o.jsonl")
    assert r["decision"]["action"] == "stop" and "1x1 pixels" in r["decision"]["reasons"][0]


# --------------------------------------------------------------------------- NaN model


def test_nan_emitting_onnx_detector_stops(tmp_path):
    pytest.importorskip("onnx")
    from clearway.eval.faults import nan_model

    model = nan_model(shared_path("models", "yolov8n_int8.onnx"), tmp_path / "nan.onnx")
    cfg = load_config(preset="desktop", overrides={"detector": {"model": str(model)}})
    with Pipeline.from_config(cfg) as pipe:
        r = pipe(Frame(walk(1)[0]))
    assert r.decision.action is Action.STOP
    assert r.errors and r.errors[0].stage == "detector" and "NaN" in r.errors[0].message
    assert r.detections is None  # the NaN output is not read as "no objects"


# --------------------------------------------------------------------------- dead right camera


def _kitti(width: int = 640):
    from clearway.io.sources import resize_to_width

    left = cv2.imread(str(shared_path(*KITTI, "image_2", "000107.png")))
    right = cv2.imread(str(shared_path(*KITTI, "image_3", "000107.png")))
    return resize_to_width(left, width), resize_to_width(right, width)


def test_dead_right_camera_never_far_never_safe_and_stops_for_in_path_cars():
    left, _ = _kitti()
    cfg = load_config(preset="vehicle", overrides={"stereo": {"calibration": str(shared_path(*KITTI, "calib",
                                                                                              "000107.txt"))},
                                                   "camera": {"enabled": False}})  # no monocular geometry
    with Pipeline.from_config(cfg) as pipe:
        r = pipe(Frame(left, right=np.zeros_like(left)))
    assert len(r.detections) >= 5
    tiers = set(r.detections.data["tier"].tolist())
    assert "far" not in tiers and tiers == {"unknown"}
    levels = {w.level.value for w in r.warnings if w.kind == "collision"}
    assert "safe" not in levels
    assert r.decision.action is Action.STOP and r.decision.rule == "stereo_down"
    assert "right camera" in r.decision.reasons[0]
    assert r.extras["health"]["right"]["kind"] == "black"


def test_dead_right_camera_falls_back_to_monocular_geometry():
    left, _ = _kitti()
    cfg = load_config(preset="vehicle", overrides={"stereo": {"calibration": str(shared_path(*KITTI, "calib",
                                                                                              "000107.txt"))}})
    with Pipeline.from_config(cfg) as pipe:
        r = pipe(Frame(left, right=np.zeros_like(left)))
    assert r.extras["health"]["right"]["kind"] == "black"
    tiers = set(r.detections.data["tier"].tolist())
    assert tiers and "unknown" not in tiers and np.isfinite(r.detections.distance_m).all()
    assert r.decision.action is not Action.FORWARD
    assert any("monocular geometry" in x for x in r.decision.reasons), r.decision.reasons


def test_dead_right_camera_with_mono_depth_falls_back_to_it():
    left, _ = _kitti()
    cfg = load_config(preset="vehicle", overrides={
        "stereo": {"calibration": str(shared_path(*KITTI, "calib", "000107.txt"))},
        "depth": {"enabled": True, "model": "clearway-fastdepth-224"}})
    with Pipeline.from_config(cfg) as pipe:
        r = pipe(Frame(left, right=np.zeros_like(left)))
    assert r.depth is not None and r.depth.source != "stereo"
    assert r.decision.rule != "stereo_down"
    assert any("monocular depth" in x for x in r.decision.reasons)


def test_healthy_pair_keeps_stereo_distances():
    left, right = _kitti()
    cfg = load_config(preset="vehicle", overrides={"stereo": {"calibration": str(shared_path(*KITTI, "calib",
                                                                                              "000107.txt"))}})
    with Pipeline.from_config(cfg) as pipe:
        r = pipe(Frame(left, right=right))
    assert "stereo_down" not in r.extras and np.isfinite(r.detections.distance_m).sum() >= 4


def test_unknown_metric_distance_is_not_far_in_zones():
    from clearway.reasoning.zones import classify

    dets = Detections([[300, 100, 340, 200]], [0.9], [2], {2: "car"}, distance_m=[np.nan])
    nearness = np.zeros((360, 640), np.float32)  # what the stereo stage fills where disparity is invalid
    depth = DepthMap(nearness, metric_m=np.full((360, 640), np.nan, np.float32), source="stereo")
    objs = classify(dets, depth, 640, frame_height=360)
    assert objs.tier.tolist() == ["unknown"] and np.isnan(objs.nearness[0])


def test_unknown_distance_weighs_as_near_in_the_side_choice():
    from clearway.reasoning.engine import object_risk
    from clearway.reasoning.zones import SceneObjects

    objs = SceneObjects(np.array(["left", "right"], object), np.array(["unknown", "near"], object),
                        np.array([np.nan, 0.9], np.float32), np.array([np.nan, np.nan], np.float32),
                        np.array(["person", "person"], object), np.array([1.0, 1.0], np.float32),
                        np.array(["none", "nearness"], object))
    risk = object_risk(objs)
    assert risk[0] >= risk[1]  # unknown counts as near (1.0), not 0.5


def test_collision_level_of_unknown_distance_is_caution_even_when_tracked():
    from clearway.config import CollisionConfig
    from clearway.stereo.collision import CollisionMonitor

    mon = CollisionMonitor(CollisionConfig(speed_mps=13.9))
    dets = Detections([[0, 0, 5, 5]], [0.9], [2], {2: "car"}, track_id=[7], distance_m=[np.nan])
    levels = [mon.update(dets, t / 10)[0].level.value for t in range(5)]
    assert levels == ["caution"] * 5


# --------------------------------------------------------------------------- mapping failures


def _desktop_with(stage, group: str = "mapping", **over):
    cfg = load_config(preset="desktop", overrides=over)
    pipe = Pipeline.from_config(cfg)
    pipe.groups[group].insert(0, stage)
    return pipe


def test_failing_mapping_stage_stops_naming_the_stage():
    def boom(result):
        raise RuntimeError("map exploded")

    with _desktop_with(FunctionStage("mapper", boom)) as pipe:
        r = pipe(Frame(walk(1)[0]))
    assert r.decision.action is Action.STOP
    assert "mapping failed (mapper: map exploded)" in r.decision.reasons[0]
    assert r.extras["failed_stages"] == ["mapper"]
    assert r.grid.occupancy.all()


def test_failing_reasoning_stage_stops_naming_the_stage():
    def boom(result):
        raise ValueError("bad rule")

    with _desktop_with(FunctionStage("judge", boom), group="reasoning") as pipe:
        r = pipe(Frame(walk(1)[0]))
    assert r.decision.action is Action.STOP and "reasoning failed (judge: bad rule)" in r.decision.reasons[0]


def test_nan_obstacle_map_is_a_mapping_error_and_stops():
    def nan_map(result):
        result.obstacle_map = np.full(result.frame.image.shape[:2], np.nan, np.float32)

    with _desktop_with(FunctionStage("nan_map", nan_map)) as pipe:
        r = pipe(Frame(walk(1)[0]))
    assert r.decision.action is Action.STOP
    assert r.errors[0].stage == "nan_map" and "obstacle_map" in r.errors[0].message and "NaN" in r.errors[0].message
    assert r.obstacle_map is None  # the grid never read it


def test_infinite_metric_depth_with_max_range_stops():
    def inf_depth(result):
        h, w = result.frame.image.shape[:2]
        result.depth = DepthMap(np.zeros((h, w), np.float32), metric_m=np.full((h, w), np.inf, np.float32))

    with _desktop_with(FunctionStage("depth", inf_depth), group="perception", grid={"max_range_m": 5.0}) as pipe:
        r = pipe(Frame(walk(1)[0]))
    assert r.decision.action is Action.STOP
    assert any(e.stage == "depth" and "infinite" in e.message for e in r.errors)


def test_fusion_without_detector_stops_every_frame(tmp_path):
    res = invoke("run", shared_path(*WALK), "--preset", "glasses", "--set", "detector.enabled=false", "--set",
                 "fusion.enabled=true", "--no-speech", "--max-frames", 3, "--jsonl", tmp_path / "o.jsonl",
                 "--no-progress")
    assert res.exit_code == 0, res.output
    recs = records(tmp_path / "o.jsonl")
    assert len(recs) == 3 and all(r["decision"]["action"] == "stop" for r in recs)
    assert all("mapping failed (fusion" in r["decision"]["reasons"][0] for r in recs)


# --------------------------------------------------------------------------- start-up


def test_face_only_model_is_refused_at_start_up():
    cfg = load_config(preset="desktop", overrides={"detector": {"model": "clearway-fomo-face", "family": "fomo"}})
    with pytest.raises(ConfigError, match="cannot see obstacles.*'face'.*pipeline.allow_blind"):
        Pipeline.from_config(cfg)
    cfg = load_config(preset="desktop", overrides={"detector": {"model": "clearway-fomo-face", "family": "fomo"},
                                                   "pipeline": {"allow_blind": True}})
    with Pipeline.from_config(cfg) as pipe:
        assert pipe.stage("detector")


def test_mcu_preset_sees_obstacles(tmp_path):
    res = invoke("run", shared_path(*WALK), "--preset", "mcu", "--max-frames", 3, "--jsonl", tmp_path / "o.jsonl",
                 "--no-progress")
    assert res.exit_code == 0, res.output
    recs = records(tmp_path / "o.jsonl")
    assert len(recs) == 3 and any(d["class_name"] == "person" for r in recs for d in r["detections"])


def test_a_detector_restricted_to_non_obstacle_classes_is_refused():
    cfg = load_config(preset="desktop", overrides={"detector": {"classes": ["cup", "fork"]}})
    with pytest.raises(ConfigError, match="cannot see obstacles"):
        Pipeline.from_config(cfg)


def test_no_perception_stage_is_a_start_up_error_that_says_what_to_add(tmp_path):
    res = invoke("run", shared_path(*WALK), "--preset", "desktop", "--set", "detector.enabled=false",
                 "--no-progress")
    assert res.exit_code == 2
    assert "no perception stage" in res.output and "--preset desktop" in res.output and "--model" in res.output


def test_run_without_preset_runs_desktop(tmp_path):
    res = invoke("run", shared_path(*WALK), "--max-frames", 2, "--jsonl", tmp_path / "o.jsonl", "--no-progress")
    assert res.exit_code == 0, res.output
    start = json.loads((tmp_path / "o.jsonl").read_text().splitlines()[0])
    assert start["config"]["preset"] == "desktop" and start["config"]["detector"]["enabled"]


def test_startup_obstacle_vocabulary():
    from clearway.startup import is_obstacle_class

    assert all(is_obstacle_class(c) for c in ("person", "Car", "Pedestrian", "traffic_light", "Stairs", "obstacle"))
    assert not any(is_obstacle_class(c) for c in ("face", "cup", "fork", "toothbrush", "background"))
