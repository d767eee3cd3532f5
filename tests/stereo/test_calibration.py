import numpy as np
import pytest
from click.testing import CliRunner

from clearway.errors import CalibrationError, InputError
from clearway.stereo.calibration import (
    StereoCalibration,
    detect_format,
    load_calibration,
    rectified_calibration,
)

from support.paths import shared_path
from support.stereo_synth import K_TRUE, T_TRUE, chessboard_pairs


def test_kitti_object_000107():
    p = shared_path("data", "stereo", "kitti_object_000107", "calib", "000107.txt")
    c = load_calibration(p)
    assert detect_format(p) == "kitti_object" and c.rectified
    assert c.focal_px == pytest.approx(721.54, abs=0.01)
    assert c.baseline_m == pytest.approx(0.533, abs=0.0005)
    assert c.focal_px * c.baseline_m == pytest.approx(384.38, abs=0.01)  # DATA.md: Z = 384.38 / d
    assert c.principal_point == pytest.approx((609.5593, 172.854))


def test_middlebury_with_doffs():
    c = load_calibration(shared_path("data", "stereo", "middlebury2014_Q", "Adirondack", "calib.txt"))
    assert c.focal_px == pytest.approx(1038.018)
    assert c.baseline_m == pytest.approx(0.176252)
    assert c.doffs == pytest.approx(53.271)
    assert c.image_size == (718, 496)


def test_kitti_raw_layout_drivingstereo_baseline_from_T():
    c = load_calibration(shared_path("data", "stereo", "drivingstereo", "calib_2018-07-11-14-48-52.txt"))
    assert detect_format(c.source.split(" (")[0]) == "kitti_raw"
    assert c.focal_px == pytest.approx(1003.556)
    assert c.baseline_m == pytest.approx(0.5446, abs=1e-3)  # not the full-size P_rect[0,3]/f = 1.089 m
    assert c.image_size == (881, 400)
    assert any("T_103" in n for n in c.notes)


def test_kitti_raw_cam_to_cam(tmp_path):
    # KITTI raw calib_cam_to_cam.txt layout (values of drive 2011_09_26, cameras 02/03)
    text = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_02: 1.392000e+03 5.120000e+02
T_02: 5.956621e-02 2.900141e-04 2.577209e-03
S_rect_02: 1.242000e+03 3.750000e+02
{P_rect_02}
T_03: -4.731050e-01 5.551470e-03 -5.250882e-03
S_rect_03: 1.242000e+03 3.750000e+02
{P_rect_03}
"""
    p2 = "7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 2.745884e-03"
    p3 = "7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 2.729905e-03"
    text = text.replace("{P_rect_02}", "P_rect_02: " + p2).replace("{P_rect_03}", "P_rect_03: " + p3)
    p = tmp_path / "calib_cam_to_cam.txt"
    p.write_text(text)
    c = load_calibration(p)
    assert c.focal_px == pytest.approx(721.5377)
    assert c.baseline_m == pytest.approx(0.53273, abs=1e-4)
    assert c.image_size == (1242, 375) and not c.notes


def _rig():
    return StereoCalibration(K_TRUE, [0.01, -0.02, 0, 0, 0], K_TRUE, np.zeros(5), np.eye(3), T_TRUE, (640, 480))


def test_yaml_round_trip_opencv_readable(tmp_path):
    import cv2

    c = _rig()
    path = c.save_yaml(tmp_path / "rig.yaml", rms=0.2)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert np.allclose(fs.getNode("K1").mat(), K_TRUE)
    fs.release()
    back = load_calibration(path)
    assert np.allclose(back.K1, c.K1) and np.allclose(back.T, c.T) and np.allclose(back.D1, c.D1)
    assert back.image_size == (640, 480) and not back.rectified


def test_plain_json_and_yaml(tmp_path):
    import json

    d = {"K1": K_TRUE.tolist(), "K2": K_TRUE.tolist(), "R": np.eye(3).tolist(), "T": [-120, 0, 0],
         "units": "mm", "image_size": [640, 480]}
    (tmp_path / "c.json").write_text(json.dumps(d))
    c = load_calibration(tmp_path / "c.json")
    assert c.baseline_m == pytest.approx(0.12) and np.allclose(c.D1, 0)
    (tmp_path / "c.yaml").write_text("K1: [[700,0,320],[0,700,240],[0,0,1]]\nK2: [700,0,320,0,700,240,0,0,1]\n"
                                     "R: [1,0,0,0,1,0,0,0,1]\nT: [-0.1, 0, 0]\nwidth: 640\nheight: 480\n")
    assert load_calibration(tmp_path / "c.yaml").baseline_m == pytest.approx(0.1)


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "nope.yaml")
    (tmp_path / "x.txt").write_text("hello\n")
    with pytest.raises(CalibrationError, match="unknown calibration format"):
        load_calibration(tmp_path / "x.txt")
    (tmp_path / "k.yaml").write_text("K1: [1, 2]\nK2: [700,0,320,0,700,240,0,0,1]\nR: [1,0,0,0,1,0,0,0,1]\n"
                                     "T: [-0.1, 0, 0]\nimage_size: [640, 480]\n")
    with pytest.raises(CalibrationError, match="K1 must be 3x3"):
        load_calibration(tmp_path / "k.yaml")


@pytest.mark.parametrize("baseline", [0.0, -0.3])
def test_zero_or_negative_baseline(baseline):
    with pytest.raises(CalibrationError, match="baseline must be positive"):
        rectified_calibration(700.0, baseline, (640, 480))


def test_negative_focal_and_swapped_kitti(tmp_path):
    with pytest.raises(CalibrationError, match="focal length must be positive"):
        rectified_calibration(-5.0, 0.1, (640, 480))
    src = shared_path("data", "stereo", "kitti_object_000107", "calib", "000107.txt").read_text()
    swapped = src.replace("P2:", "PX:").replace("P3:", "P2:").replace("PX:", "P3:")
    (tmp_path / "s.txt").write_text(swapped)
    with pytest.raises(CalibrationError, match="swapped"):
        load_calibration(tmp_path / "s.txt")


def test_frame_size_check():
    c = rectified_calibration(700.0, 0.1, (640, 480))
    c.check_frame(640, 480)
    with pytest.raises(InputError, match="640x480"):
        c.check_frame(320, 240)


def test_calibrate_cli_round_trip(tmp_path):
    import cv2

    from clearway.cli.calibrate import command

    lefts, rights = chessboard_pairs(10)
    (tmp_path / "L").mkdir()
    (tmp_path / "R").mkdir()
    for i, (a, b) in enumerate(zip(lefts, rights)):
        cv2.imwrite(str(tmp_path / "L" / f"{i:02d}.png"), a)
        cv2.imwrite(str(tmp_path / "R" / f"{i:02d}.png"), b)
    out = tmp_path / "rig.yaml"
    res = CliRunner().invoke(command, [str(tmp_path / "L"), str(tmp_path / "R"), "--pattern", "9x6",
                                       "--square", "0.03", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "RMS reprojection error" in res.output
    c = load_calibration(out)
    assert c.K1[0, 0] == pytest.approx(700.0, rel=0.01) and c.K2[1, 1] == pytest.approx(700.0, rel=0.01)
    assert c.baseline_m == pytest.approx(np.linalg.norm(T_TRUE), rel=0.01)
    rms = float(out.read_text().split("rms_px:")[1].split()[0])
    assert rms < 0.5


def test_calibrate_cli_errors(tmp_path):
    from clearway.cli.calibrate import command

    (tmp_path / "L").mkdir()
    res = CliRunner().invoke(command, [str(tmp_path / "L"), str(tmp_path / "L")])
    assert res.exit_code == 2 and "no images found" in res.output
    res = CliRunner().invoke(command, [str(tmp_path / "L"), "--pattern", "nine"])
    assert res.exit_code == 2 and "--pattern" in res.output
