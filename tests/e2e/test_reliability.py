"""Covered camera: the glasses, pi, desktop and vehicle presets detect a covered camera within
0.5 s, through the real run loop on real footage; and the ``eval faults`` table."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from clearway.cli.main import cli
from clearway.eval.faults import covered_frame, walk_frames

from support.paths import shared_path

FPS = 30.0
REAL, COVERED = 20, 30  # frames of real footage, then frames with a hand over the lens


@pytest.fixture(autouse=True)
def _models(monkeypatch):
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))


def write_video(path, frames):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (w, h))
    for f in frames:
        vw.write(f)
    vw.release()
    return path


def covered_clip(real):
    shape = real[0].shape[:2]
    return real + [covered_frame(shape, "dark" if i % 2 else "lit", i) for i in range(COVERED)]


def frame_records(path):
    recs = [json.loads(x) for x in path.read_text().splitlines()]
    return [r for r in recs if r.get("kind", "frame") == "frame" and "decision" in r]


def run_cli(*args):
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 0, res.output
    return res


def detection_delay(recs):
    """Seconds from the cover to the first STOP camera_blocked; also the real frames wrongly flagged."""
    t_cover = REAL / FPS
    false = [r["frame"] for r in recs if r["timestamp"] < t_cover - 1e-6 and r["decision"]["rule"] == "camera_blocked"]
    after = [r for r in recs if r["timestamp"] >= t_cover - 1e-6]
    first = next(r for r in after if r["decision"]["rule"] == "camera_blocked")
    forward_after = [r["frame"] for r in after if r["decision"]["action"] == "forward"]
    return first["timestamp"] - t_cover, false, forward_after, after


@pytest.mark.parametrize("preset", ["desktop", "pi", "glasses"])
def test_covered_camera_detected_within_half_a_second(tmp_path, preset):
    clip = write_video(tmp_path / "walk_covered.avi", covered_clip(walk_frames(shared_path("data"), REAL, 854)))
    extra = ["--no-speech"] if preset == "glasses" else []
    run_cli("run", clip, "--preset", preset, "--jsonl", tmp_path / "o.jsonl", "--no-progress", *extra)
    delay, false, forward_after, after = detection_delay(frame_records(tmp_path / "o.jsonl"))
    assert false == []  # no real frame is "camera blocked"
    assert delay <= 0.5
    assert forward_after == [] and all(r["decision"]["action"] == "stop" for r in after)


def test_vehicle_covered_left_camera_detected_within_half_a_second(tmp_path):
    left = cv2.imread(str(shared_path("data", "stereo", "kitti_object_000107", "image_2", "000107.png")))
    right = cv2.imread(str(shared_path("data", "stereo", "kitti_object_000107", "image_3", "000107.png")))
    rng = np.random.default_rng(0)
    # a parked car's camera still has sensor noise: the same scene, slightly different every frame
    def noisy(img):
        return np.clip(img.astype(np.int16) + rng.integers(-2, 3, img.shape), 0, 255).astype(np.uint8)
    lefts = covered_clip([noisy(left) for _ in range(REAL)])
    rights = [noisy(right) for _ in range(REAL + COVERED)]
    lv = write_video(tmp_path / "left.avi", lefts)
    rv = write_video(tmp_path / "right.avi", rights)
    calib = shared_path("data", "stereo", "kitti_object_000107", "calib", "000107.txt")
    run_cli("run", lv, "--right", rv, "--preset", "vehicle", "--calibration", calib, "--jsonl", tmp_path / "o.jsonl",
            "--no-progress")
    delay, false, forward_after, _ = detection_delay(frame_records(tmp_path / "o.jsonl"))
    assert false == [] and delay <= 0.5 and forward_after == []


def test_vehicle_covered_right_camera_takes_stereo_down_without_forward(tmp_path):
    left = cv2.imread(str(shared_path("data", "stereo", "kitti_object_000107", "image_2", "000107.png")))
    right = cv2.imread(str(shared_path("data", "stereo", "kitti_object_000107", "image_3", "000107.png")))
    lv = write_video(tmp_path / "left.avi", [left] * 6)
    covered = [covered_frame(right.shape[:2], "dark", i) for i in range(3)]
    rv = write_video(tmp_path / "right.avi", [right] * 3 + covered)
    calib = shared_path("data", "stereo", "kitti_object_000107", "calib", "000107.txt")
    run_cli("run", lv, "--right", rv, "--preset", "vehicle", "--calibration", calib, "--jsonl", tmp_path / "o.jsonl",
            "--no-progress")
    recs = frame_records(tmp_path / "o.jsonl")
    down = recs[3:]
    assert all("stereo_down" not in r["extras"] for r in recs[:3])
    assert all(r["decision"]["action"] != "forward" for r in down)
    assert all(r["extras"]["health"]["right"]["kind"] == "black" for r in down)
    # cars in the path: distance from the monocular geometry (vehicle preset), else unknown -> stereo_down STOP
    assert all(r["decision"]["rule"] == "stereo_down"
               or any("monocular geometry" in x for x in r["decision"]["reasons"]) for r in down)


def test_eval_faults_probes_and_table(tmp_path):
    from clearway.eval.faults import run_faults, table

    rows = run_faults(shared_path("data"), shared_path("models"), frames=5,
                      only=["black_stream", "tiny_image", "smoothing_huge", "face_model_refused", "folder_first_bad"])
    probed = [r for r in rows if r.verdict != "skip"]
    assert len(probed) == 5 and all(r.verdict == "pass" for r in probed), [r.to_dict() for r in probed]
    md = table(rows)
    assert md.splitlines()[0] == "| # | fault | expected | observed | verdict |"
    assert "camera_blocked" in md and "not probed here" in md


def test_eval_faults_cli_refuses_a_wrong_folder(tmp_path):
    res = CliRunner().invoke(cli, ["eval", "faults", str(tmp_path)])
    assert res.exit_code == 2 and "not the shared data folder" in res.output
