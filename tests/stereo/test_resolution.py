"""Stereo calibration: it follows the frame size, and implausible calibrations are refused."""

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.config import load_config
from clearway.errors import CalibrationError
from clearway.stereo.calibration import load_calibration, rectified_calibration
from clearway.stereo.distance import box_depth_median
from clearway.stereo.stage import build_disparity
from clearway.types import Frame, FrameResult

from support.paths import REPO, fixtures_root, shared_path

KITTI = ("data", "stereo", "kitti_object_000107")


def _kitti_paths():
    base = shared_path(*KITTI)
    return base / "image_2" / "000107.png", base / "image_3" / "000107.png", base / "calib" / "000107.txt"


@pytest.mark.parametrize("target_width", ["640", "none"])
def test_readme_vehicle_command_distances_match_lidar(tmp_path, monkeypatch, target_width):
    """The README's vehicle command: per-object distances within 5 % of the KITTI LiDAR at 0-30 m."""
    from clearway.cli.main import cli

    shared_path("models", "yolov8n_full_integer_quant.tflite")
    monkeypatch.setenv("CLEARWAY_MODEL_PATH", str(fixtures_root() / "models"))
    left, right, calib = _kitti_paths()
    out = tmp_path / "run.jsonl"
    res = CliRunner().invoke(cli, ["run", str(left), "--right", str(right), "--preset", "vehicle",
                                    "--calibration", str(calib), "--set", f"source.target_width={target_width}",
                                    "--jsonl", str(out), "-q", "--no-progress"])
    assert res.exit_code == 0, res.output
    frame = next(r for r in map(json.loads, out.read_text().splitlines()) if r.get("kind") == "frame")
    assert not frame["errors"]
    w = frame["size"][0]
    assert w == (640 if target_width == "640" else 1242)
    lidar = cv2.imread(str(shared_path(*KITTI, "depth_lidar", "000107_filtered.png")), cv2.IMREAD_UNCHANGED) / 256.0
    scale = lidar.shape[1] / w
    checked = 0
    for det in frame["detections"]:
        box = np.array([det["xyxy"]], np.float64) * scale
        gt, n = box_depth_median(np.where(lidar > 0, lidar, np.nan), box, 0.5)
        if not (n[0] >= 20 and gt[0] < 30.0):
            continue
        checked += 1
        assert det["distance_m"] == pytest.approx(gt[0], rel=0.05), (det, gt[0])
        assert det["distance_sigma_m"] > 0
    assert checked >= 3  # the three cars LiDAR sees nearer than 30 m


def test_kitti_baseline_x1000_is_refused(tmp_path):
    src = shared_path(*KITTI, "calib", "000107.txt")
    lines = []
    for line in src.read_text().splitlines():
        if line.startswith("P3:"):
            vals = [float(v) for v in line.split()[1:]]
            vals[3] *= 1000.0
            line = "P3: " + " ".join(f"{v:.12e}" for v in vals)
        lines.append(line)
    bad = tmp_path / "000107_mm.txt"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(CalibrationError, match=r"000107_mm\.txt.*baseline 4\d\d\.\d m"):
        load_calibration(bad)
    # the plausible range is a setting: a big rig can widen it
    assert load_calibration(bad, max_baseline_m=1000.0).baseline_m > 400


def test_zero_and_tiny_baselines_are_refused(tmp_path):
    with pytest.raises(CalibrationError, match="baseline"):
        rectified_calibration(700.0, 0.0, (640, 480))
    p = tmp_path / "tiny.yaml"
    p.write_text("K1: [[500,0,320],[0,500,240],[0,0,1]]\nK2: [[500,0,320],[0,500,240],[0,0,1]]\n"
                 "R: [[1,0,0],[0,1,0],[0,0,1]]\nT: [-0.001, 0, 0]\nimage_size: [640, 480]\nrectified: 1\n")
    with pytest.raises(CalibrationError, match=r"tiny\.yaml.*0\.001 m"):
        load_calibration(p)


def test_focal_length_implausible_for_image_size(tmp_path):
    p = tmp_path / "f.yaml"
    p.write_text("K1: [[50000,0,320],[0,50000,240],[0,0,1]]\nK2: [[50000,0,320],[0,50000,240],[0,0,1]]\n"
                 "R: [[1,0,0],[0,1,0],[0,0,1]]\nT: [-0.1, 0, 0]\nimage_size: [640, 480]\nrectified: 1\n")
    with pytest.raises(CalibrationError, match=r"f\.yaml.*focal length 50000"):
        load_calibration(p)


@pytest.mark.parametrize("fmt", ["kitti_object", "kitti_raw", "middlebury", "opencv"])
def test_rescaled_every_format(tmp_path, fmt):
    if fmt == "kitti_object":
        c = load_calibration(shared_path(*KITTI, "calib", "000107.txt")).with_image_size(1242, 375)
    elif fmt == "kitti_raw":
        c = load_calibration(shared_path("data", "stereo", "drivingstereo", "calib_2018-07-11-14-48-52.txt"))
    elif fmt == "middlebury":
        c = load_calibration(shared_path("data", "stereo", "middlebury2014_Q", "Adirondack", "calib.txt"))
    else:
        path = rectified_calibration(800.0, 0.12, (1280, 720), cx=650.0, cy=350.0, doffs=3.0).save_yaml(
            tmp_path / "c.yaml")
        c = load_calibration(path)
    w, h = c.image_size
    half = c.rescaled(w // 2, h // 2)
    sx = (w // 2) / w
    assert half.image_size == (w // 2, h // 2)
    assert half.focal_px == pytest.approx(c.focal_px * sx, rel=0.01)
    assert half.principal_point[0] == pytest.approx((c.principal_point[0] + 0.5) * sx - 0.5, abs=0.01)
    assert half.doffs == pytest.approx(c.doffs * sx, rel=1e-6)
    assert half.baseline_m == c.baseline_m
    # Z = f B / (d + doffs) is the same scene point at both sizes
    d_full = 40.0
    z_full = c.focal_px * c.baseline_m / (d_full + c.doffs)
    assert half.focal_px * half.baseline_m / (d_full * sx + half.doffs) == pytest.approx(z_full, rel=0.01)
    assert c.rescaled(w, h).focal_px == c.focal_px
    with pytest.raises(CalibrationError, match="aspect"):
        c.rescaled(w, h // 3)  # a calibration for another resolution (different aspect) is refused


def test_kitti_object_size_comes_from_the_first_frame():
    c = load_calibration(shared_path(*KITTI, "calib", "000107.txt"))
    assert not c.size_known
    with pytest.raises(CalibrationError, match="principal point"):
        c.with_image_size(640, 193)  # the file belongs to the 1242-wide camera, not a 640 crop
    assert c.with_image_size(1242, 375).size_known


def test_stage_rescales_kitti_calibration_for_resized_frames():
    left, right, calib = _kitti_paths()
    L, R = cv2.imread(str(left)), cv2.imread(str(right))
    small = [cv2.resize(im, (640, 193), interpolation=cv2.INTER_AREA) for im in (L, R)]
    cfg = load_config(overrides={"stereo": {"enabled": True, "calibration": str(calib), "num_disparities": 64}})
    r = FrameResult(Frame(small[0], right=small[1], raw_size=(1242, 375)))
    build_disparity(cfg)(r)
    assert r.disparity.focal_px == pytest.approx(721.5377 * 640 / 1242, rel=1e-3)
    # a resized frame without its native size cannot be placed: refused, not guessed
    r2 = FrameResult(Frame(small[0], right=small[1]))
    with pytest.raises(CalibrationError, match="principal point"):
        build_disparity(cfg)(r2)


def test_source_records_the_native_size(tmp_path):
    from clearway.config import SourceConfig
    from clearway.io.sources import open_source

    left, right, _ = _kitti_paths()
    src = open_source(str(left), SourceConfig(target_width=640, stereo_layout="pair"), right=str(right))
    frame = next(iter(src.frames()))
    src.close()
    assert frame.width == 640 and frame.raw_size == (1242, 375)


def test_environment_has_no_separate_contrib_extra():

    import tomllib

    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "contrib" not in pyproject["project"]["optional-dependencies"]
    assert any(d.startswith("opencv-contrib-python-headless") for d in pyproject["project"]["dependencies"])


@settings(max_examples=60, deadline=None)
@given(f=st.floats(200, 3000), b=st.floats(0.05, 1.5), w=st.integers(320, 2000), aspect=st.floats(0.3, 1.0),
       s=st.floats(0.2, 2.0), doffs=st.floats(0, 60), z=st.floats(1.0, 80.0))
def test_rescaled_keeps_metric_depth_and_round_trips(f, b, w, aspect, s, doffs, z):
    h = max(16, round(w * aspect))
    c = rectified_calibration(f, b, (w, h), doffs=doffs)
    w2, h2 = max(16, round(w * s)), max(16, round(h * s))
    if abs(w2 / w - h2 / h) > 0.01 * max(w2 / w, h2 / h):
        return  # rounding changed the aspect: refused by design
    c2 = c.rescaled(w2, h2)
    # a point at depth z has disparity f*B/z - doffs; its pixel disparity scales with the image width
    d = f * b / z - doffs
    d2 = d * w2 / w
    assert c2.focal_px * c2.baseline_m / (d2 + c2.doffs) == pytest.approx(z, rel=1e-6)
    back = c2.rescaled(w, h)
    assert back.K1 == pytest.approx(c.K1, rel=1e-9, abs=1e-9) and back.doffs == pytest.approx(c.doffs)
