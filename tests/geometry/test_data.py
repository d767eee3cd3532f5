"""Geometry on real data (KITTI labels, highway stills) and on synthetic frames with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clearway.config import load_config
from clearway.geometry import CameraModel, HorizonEstimator, horizon_from_lines, horizon_from_objects


def _kitti(shared):
    return shared("data", "depth", "kitti_object")


def _detector(shared):
    return str(shared("models", "yolov8n_full_integer_quant.tflite"))


# --------------------------------------------------------------------------- KITTI distances


def test_kitti_label_boxes_distance_within_10_percent(shared):
    from clearway.eval.distance import eval_distance

    cfg = load_config(overrides=["camera.height_m=1.65", "camera.horizon='auto'"])
    r = eval_distance(_kitti(shared), cfg, boxes="labels", progress=False)
    assert r.metrics["matched"] == r.metrics["objects"] == 11
    assert r.metrics["target"]["median_rel_5_50"] <= 0.10
    # the label's own z (box centre) is about half a car length beyond what the camera sees
    car = {t["range_m"][0]: t for t in r.metrics["car"]["geometry_vs_label_z"]}
    assert car[5.0]["bias"] < -1.0


def test_kitti_detector_distances_meet_the_issue_targets(shared):
    """KITTI detector distances within the accuracy targets: left image + calibration only, cars and pedestrians."""
    from clearway.eval.distance import eval_distance

    cfg = load_config(overrides=["camera.height_m=1.65", "camera.horizon='auto'"])
    r = eval_distance(_kitti(shared), cfg, detector=_detector(shared), boxes="detector", progress=False)
    assert r.metrics["matched"] >= 8
    assert r.metrics["target"]["median_rel_5_50"] <= 0.10
    assert r.metrics["target"]["mae_20_30"] <= 1.5
    assert all(i["geometry_m"] is None or i["geometry_m"] > 0 for i in r.items)


# --------------------------------------------------------------------------- highway stills: corridor


def test_highway_adjacent_lane_cars_are_outside_the_corridor(shared):
    import cv2

    from clearway.pipeline import Pipeline
    from clearway.types import Frame

    folder = shared("data", "guidance", "udacity_highway_stills")
    cfg = load_config(preset="vehicle", overrides=[
        "stereo.enabled=false", "collision.enabled=false", "detector.track=false",
        f"detector.model='{_detector(shared)}'"])
    cars = 0
    with Pipeline.from_config(cfg) as pipe:
        for path in sorted(folder.glob("*.jpg")):
            pipe.reset()  # independent stills, not a clip
            r = pipe(Frame(cv2.imread(str(path)), 0, 0.0))
            g = r.extras["geometry"]
            # no calibration: the horizon is estimated (lines / cars), never the image centre's guess
            assert g["horizon_source"] == "auto" and g["horizon_cues"]
            # the road's vanishing point is at rows 300-320 of these 540-row frames (by eye); pitch 0 would say 270
            assert 0.54 * r.frame.height < g["horizon_row"] < 0.6 * r.frame.height
            d = r.detections
            if not len(d):
                continue
            is_car = np.isin(d.class_name, ["car", "truck", "bus"])
            cars += int(is_car.sum())
            # in these stills no vehicle is in the ego lane: every one is in another lane
            assert (d.data["in_path"][is_car] == 0).all(), path.name
            assert set(d.data["zone"][is_car]) <= {"left", "right"}
    assert cars >= 5


# --------------------------------------------------------------------------- horizon on synthetic frames


@pytest.mark.parametrize("pitch_deg", [-4.0, 0.0, 3.0, 8.0])
def test_horizon_from_lane_lines_with_known_pitch(pitch_deg):
    import cv2

    cam = CameraModel.from_fov(70, 640, 360, 1.5, math.radians(pitch_deg))
    img = np.full((360, 640, 3), 60, np.uint8)
    z = np.array([2.0, 80.0])
    for x in (-5.4, -1.8, 1.8, 5.4):  # lane markings on a flat road
        u, v = cam.project(np.array([x, x]), np.array([1.5, 1.5]), z)
        cv2.line(img, (round(u[0]), round(v[0])), (round(u[1]), round(v[1])), (255, 255, 255), 3)
    cue = horizon_from_lines(img)
    assert cue is not None
    assert cue.row == pytest.approx(cam.horizon_row, abs=3.0)


@pytest.mark.parametrize("pitch_deg", [-3.0, 0.0, 5.0])
def test_horizon_from_people_with_known_pitch(pitch_deg):
    cam = CameraModel.from_fov(70, 640, 360, 1.6, math.radians(pitch_deg))
    boxes = []
    for x, z in ((-2.0, 6.0), (1.0, 9.0), (3.0, 15.0), (-1.0, 25.0)):
        u, v = cam.project(np.array([x, x]), np.array([1.6, 1.6 - 1.70]), np.array([z, z]))
        boxes.append([u[0] - 8, v[1], u[0] + 8, v[0]])
    cue = horizon_from_objects(np.array(boxes), ["person"] * 4, 1.6, 360)
    assert cue.row == pytest.approx(cam.horizon_row, abs=2.0)


def test_horizon_estimator_smooths_and_falls_back():
    from clearway.geometry import HorizonCue

    est = HorizonEstimator(prior_row=180.0, prior_sigma=8.0, rate_px_s=18.0)
    assert est.update(0.0, []) == 180.0 and est.confidence == 0.0
    for i in range(1, 11):
        est.update(i * 0.1, [HorizonCue(200.0, 3.0, 4, "lines")])
    assert est.row == pytest.approx(200.0, abs=1.0) and est.confidence > 0.5
    # an outlier moves it little
    before = est.row
    est.update(1.1, [HorizonCue(120.0, 3.0, 1, "objects")])
    assert abs(est.row - before) < 8.0
    # a minute without cues: back to the configured horizon, confidence gone
    est.update(61.1, [])
    assert est.row == pytest.approx(180.0, abs=0.5) and est.confidence < 0.05


# --------------------------------------------------------------------------- TTC on rendered approaches


@pytest.mark.parametrize("name", ["approach_parked", "receding", "adjacent_lane"])
def test_ttc_and_warning_on_synthetic_clips(name):
    from clearway.eval.ttc import run_scenario, scenarios

    sc = next(s for s in scenarios() if s.name == name)
    r = run_scenario(sc)
    assert r["warned"] == sc.expect_warning
    if name == "approach_parked":
        assert r["median_rel"] <= 0.15
        assert r["first_warning_gt_ttc_s"] <= 2.5
    if name == "adjacent_lane":  # it grows like an approach but is out of the corridor
        assert r["scored"] > 10 and r["median_rel"] <= 0.15


# --------------------------------------------------------------------------- end to end: CLI, JSONL, video frame


def test_run_kitti_frame_end_to_end_jsonl_and_annotation(shared, tmp_path):
    import json

    import cv2
    import jsonschema
    from click.testing import CliRunner

    from clearway.cli.main import cli
    from clearway.io.outputs import record_schema

    kitti = _kitti(shared)
    out = tmp_path / "out.jsonl"
    res = CliRunner().invoke(cli, [
        "run", str(kitti / "image_2" / "000008.png"), "--no-progress", "--set", "source.target_width=640",
        "--set", f"detector.model='{_detector(shared)}'", "--set", "detector.enabled=true",
        "--set", "camera.enabled=true", "--set", f"camera.calibration='{kitti / 'calib' / '000008.txt'}'",
        "--set", "camera.image_size=[1242, 375]", "--set", "camera.height_m=1.65",
        "--set", "camera.horizon='fixed'",  # the calibration's horizon (the desktop preset estimates it)
        "--set", "geometry.corridor='vehicle'", "--jsonl", str(out)])
    assert res.exit_code == 0, res.output
    records = [json.loads(line) for line in out.read_text().splitlines()]
    validator = jsonschema.Draft202012Validator(record_schema())
    frames = [r for r in records if r["kind"] == "frame"]
    for r in records:
        validator.validate(r)
    dets = frames[0]["detections"]
    cars = [d for d in dets if d["class_name"] == "car" and d["xyz_m"] is not None]
    assert len(cars) >= 4
    # the labelled cars of 000008 are 5.9-31 m away (near faces); nearer boxes are lower in the image
    z = sorted(d["xyz_m"][2] for d in cars)
    assert 4.0 < z[0] < 8.0 and z[-1] < 60.0
    assert all(d["xyz_sigma_m"][2] > 0 and d["in_path"] in (0, 1) for d in cars)
    geo = frames[0]["extras"]["geometry"]
    assert geo["camera"]["size"] == [640, 193] and geo["horizon_row"] == pytest.approx(172.854 * 640 / 1242, abs=0.5)

    from clearway.io.annotate import annotate
    from clearway.types import Frame, FrameResult

    rec = frames[0]
    result = FrameResult.from_dict(rec, cv2.resize(cv2.imread(str(kitti / "image_2" / "000008.png")), (640, 193)))
    img = annotate(result)
    assert img.shape == (193, 640, 3)
    assert result.detections.xyz_m is not None and isinstance(result.frame, Frame)


def test_cli_eval_distance_and_ttc(shared, tmp_path):
    import json

    from click.testing import CliRunner

    from clearway.cli.main import cli

    out = tmp_path / "d.json"
    res = CliRunner().invoke(cli, ["eval", "distance", str(_kitti(shared)), "--boxes", "labels", "--no-progress",
                                   "--set", "camera.height_m=1.65", "--set", "camera.horizon=auto",
                                   "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "median relative error 5-50 m" in res.output and "| 000008 | Car |" in res.output
    assert json.loads(out.read_text())[0]["metrics"]["matched"] == 11
    # a folder without 3-D labels is a clear error, not a traceback
    res = CliRunner().invoke(cli, ["eval", "distance", str(shared("data", "stereo", "kitti_object_000107")),
                                   "--boxes", "labels", "--no-progress"])
    assert res.exit_code != 0 and "label_2" in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("pitch_deg", [0.0, 5.0])
def test_horizon_on_rendered_frames_with_known_pitch(pitch_deg):
    """The scene generator's ray caster: a corridor with two walls, two people and a car."""
    from clearway.synthetic.generator import generate_scene
    from clearway.synthetic.scene import Box, Person, SceneSpec, StereoCameraSpec, Wall

    cam = StereoCameraSpec(width=320, height=180, hfov_deg=70, height_m=1.6, pitch_deg=pitch_deg, fps=10,
                           speed_mps=1.0)
    spec = SceneSpec(name="horizon", duration_s=0.3, camera=cam, walls=(Wall(-2.5), Wall(2.5)),
                     obstacles=(Person(center=(-1.0, 6.0)), Person(center=(1.5, 10.0)),
                                Box(center=(0.5, 14.0), size=(1.8, 4.0, 1.5), class_name="car")))
    scene = generate_scene(spec)
    truth = CameraModel(cam.f, cam.f, cam.cx, cam.cy, 320, 180, 1.6, math.radians(pitch_deg)).horizon_row
    # configured level camera (pitch 0): the estimator must find the real pitch
    est = HorizonEstimator(prior_row=cam.cy, prior_sigma=cam.f * math.tan(math.radians(8.0)), rate_px_s=9.0)
    for f in scene.frames:
        boxes = np.array([b.xyxy for b in f.boxes])
        lines = horizon_from_lines(f.image, below_row=cam.cy - 18)
        objects = horizon_from_objects(boxes, [b.class_name for b in f.boxes], 1.6, 180)
        assert lines is not None and abs(lines.row - truth) < 3.0
        assert objects is not None and abs(objects.row - truth) < 2.0
        est.update(f.index / 10, [objects, lines])
    assert est.row == pytest.approx(truth, abs=1.5) and est.confidence > 0.5
