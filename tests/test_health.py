"""Frame health (clearway.health): thresholds against real footage and covered / damaged cameras."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clearway.config import HealthConfig, load_config
from clearway.eval.faults import covered_frame
from clearway.health import FrameHealthMonitor, assess, image_stats, thumbnail
from clearway.types import Frame

from support.paths import shared_path

IMAGE_SUFFIXES = (".png", ".jpg", ".ppm")


def _stills() -> list:
    root = shared_path("data")
    skip = ("disp", "depth_lidar", "mask", "TUM_depth", "training")
    return sorted(p for p in root.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES
                  and not any(k in str(p) for k in skip))


def test_no_false_camera_blocked_on_real_stills():
    stills = _stills()
    assert len(stills) >= 60  # KITTI, highway, COCO, Middlebury, DrivingStereo, NYU, TUM
    flagged = []
    for p in stills:
        img = cv2.imread(str(p))
        h = assess(img)
        if not h.ok:
            flagged.append((p.name, h.reason))
    assert flagged == []


def test_no_false_camera_blocked_on_the_walk_video():
    cap = cv2.VideoCapture(str(shared_path("data", "video", "shakib75bd_test_video2.mp4")))
    mon = FrameHealthMonitor()
    n = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        img = cv2.resize(img, (640, 360), interpolation=cv2.INTER_AREA)
        rec = mon.check(Frame(img, index=n, timestamp=n / 30, live=True))  # frozen check on too
        assert rec["ok"], (n, rec["left"]["reason"])
        n += 1
    cap.release()
    assert n == 682 and mon.counts["unusable"] == 0


@pytest.mark.parametrize("kind,image", [
    ("black", np.zeros((360, 640, 3), np.uint8)),
    ("black", covered_frame((360, 640), "dark")),
    ("white", np.full((360, 640, 3), 250, np.uint8)),
    ("contrast", np.full((360, 640, 3), 128, np.uint8)),
    ("detail", covered_frame((360, 640), "lit")),
])
def test_covered_or_blinded_camera_is_unusable(kind, image):
    h = assess(image)
    assert not h.ok and h.kind == kind and h.reason


def test_low_contrast_with_noise_is_flagged_as_no_contrast():
    rng = np.random.default_rng(1)
    fog = np.clip(rng.normal(140, 4, (360, 640, 3)), 0, 255).astype(np.uint8)
    h = assess(fog)
    assert not h.ok and h.kind == "contrast"


def test_size_and_decode_damage_are_unusable():
    img = np.full((640, 640, 3), 100, np.uint8)
    h = assess(img, raw_size=(1, 1))
    assert not h.ok and h.kind == "size" and "1x1" in h.reason
    real = cv2.imread(str(_stills()[0]))
    h = assess(real, decode_error="truncated JPEG")
    assert not h.ok and h.kind == "decode" and "truncated JPEG" in h.reason


def test_frozen_only_for_live_sources_after_frozen_s():
    img = cv2.imread(str(_stills()[0]))
    mon = FrameHealthMonitor(HealthConfig(frozen_s=0.5))
    file_recs = [mon.check(Frame(img, index=i, timestamp=i / 30)) for i in range(30)]
    assert all(r["ok"] for r in file_recs)  # a file may repeat a frame (static scene, frame-rate conversion)
    mon.reset()
    live = [mon.check(Frame(img, index=i, timestamp=i / 30, live=True)) for i in range(30)]
    first = next(i for i, r in enumerate(live) if not r["ok"])
    assert first == 15 and live[first]["left"]["kind"] == "frozen"
    # a changed image clears it at once
    other = cv2.flip(img, 1)
    assert mon.check(Frame(other, index=31, timestamp=31 / 30, live=True))["ok"]


def test_right_camera_is_checked_on_its_own():
    img = cv2.imread(str(_stills()[0]))
    img = cv2.resize(img, (640, 360))
    mon = FrameHealthMonitor()
    rec = mon.check(Frame(img, right=np.zeros_like(img)))
    assert rec["ok"] and rec["right"]["kind"] == "black"
    assert mon.counts["stereo_down"] == 1 and mon.counts["right_black"] == 1 and mon.counts["unusable"] == 0


def test_statistics_on_a_thumbnail():
    img = np.zeros((720, 1280), np.uint8)
    img[:, 640:] = 200
    t = thumbnail(img, 160)
    assert t.shape == (90, 160)
    m = image_stats(t)
    assert m["p1"] == 0 and m["p99"] == 200 and 99 < m["mean"] < 101 and m["std"] > 99


def test_health_config_is_validated():
    from clearway.errors import ConfigError

    with pytest.raises(ConfigError, match="health.black_p99"):
        load_config(overrides=["health.black_p99=300"])
    assert load_config(overrides=["health.enabled=false"]).health.enabled is False
