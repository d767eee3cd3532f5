"""The detector stage through the config / assembly path, with tracking and dense score maps."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clearway.config import Config, config_from_dict
from clearway.detect.stage import build
from clearway.errors import ConfigError
from clearway.tracking import Tracker
from clearway.types import Detections, Frame, FrameResult

from support.paths import asset_path, shared_path


@pytest.fixture
def env(monkeypatch, tmp_path):
    monkeypatch.setenv("CLEARWAY_CACHE", str(tmp_path))
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(shared_path("models")))


def _cfg(**det):
    return config_from_dict({"detector": {"enabled": True, **det}})


def test_disabled_and_missing_model():
    assert build(Config()) is None
    with pytest.raises(ConfigError, match="detector.model is not set"):
        build(_cfg())


def test_stage_fills_detections_and_subtimings(env):
    stage = build(_cfg(model="clearway-yolov8n-int8-tflite", classes=["person", "bus"], dilate=0.1, threads=2))
    assert stage.name == "detector"
    result = FrameResult(Frame(cv2.imread(str(asset_path("bus.jpg")))))
    stage(result)
    assert sorted(result.detections.class_name.tolist()) == ["bus"] + ["person"] * 4
    assert {"detector.preprocess", "detector.inference", "detector.postprocess"} <= set(result.timings)
    assert result.score_map is None
    assert result.to_dict()["detections"][0]["class_name"] in ("person", "bus")


def test_fomo_stage_sets_score_map(env):
    stage = build(_cfg(model="clearway-fomo-face", conf=0.5))
    img = cv2.imread(str(asset_path("zidane.jpg")))[:, 560:]
    result = FrameResult(Frame(img))
    stage(result)
    assert result.score_map.shape == (12, 12) and result.score_map.dtype == np.float32
    assert result.score_map.max() > 0.9 and len(result.detections) >= 1


def test_tracking_keeps_ids_over_frames(env):
    stage = build(_cfg(model="clearway-fastestdet", conf=0.65, track=True))
    img = cv2.imread(str(asset_path("zidane.jpg")))
    ids = []
    for k in range(4):
        shifted = np.roll(img, 6 * k, axis=1)  # camera pans slowly
        result = FrameResult(Frame(shifted, index=k))
        stage(result)
        d = result.detections
        assert d.track_id is not None and len(d.track_id) == len(d)
        ids.append({int(t) for t, n in zip(d.track_id, d.class_name) if n == "person" and t >= 0})
        assert "detector.tracking" in result.timings
    assert len(ids[-1]) == 2 and ids[-1] == ids[-2]  # the two people keep their ids
    stage.reset()


def test_tracker_unit():
    t = Tracker(min_frames=1)
    out = []
    for k in range(6):
        d = Detections(np.array([[10 + 3 * k, 10, 60 + 3 * k, 90], [300, 50, 360, 200]], np.float32),
                       [0.9, 0.85], [0, 2], {0: "person", 2: "car"})
        out.append(t.update(d).track_id.tolist())
    assert out[-1][0] != out[-1][1] and out[-1] == out[-2] == out[-3]
    assert t.update(Detections.empty()).track_id.tolist() == []
