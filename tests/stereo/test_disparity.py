import cv2
import numpy as np
import pytest

from clearway.config import StereoConfig
from clearway.errors import InputError, MissingExtraError
from clearway.metrics.stereo import disparity_metrics
from clearway.stereo import StereoMatcher, compute_disparity, load_calibration
from clearway.stereo.calibration import StereoCalibration
from clearway.stereo.colormap import colorize_disparity
from clearway.stereo.disparity import has_ximgproc, sgbm_params
from clearway.stereo.rectify import Rectifier, check_rectified, split_side_by_side

from support.paths import shared_path
from support.stereo_synth import shifted_pair, texture

GEOM = (500.0, 0.1)  # focal px, baseline m


def test_defaults():
    p = sgbm_params(StereoConfig())
    assert (p["blockSize"], p["P1"], p["P2"]) == (5, 8 * 3 * 5**2, 32 * 3 * 5**2)
    assert sgbm_params(StereoConfig(), channels=1)["P1"] == 8 * 5**2  # grey input: P1/P2 per channel count
    # speckle window 0.06 % of the image (138 px at 640x360), range 2 px
    assert (p["uniquenessRatio"], p["speckleWindowSize"], p["speckleRange"]) == (15, 138, 2)
    assert sgbm_params(StereoConfig(), image_size=(1280, 720))["speckleWindowSize"] == 553
    c = StereoConfig()
    assert (c.mode, c.grayscale, c.lr_check, c.num_disparities) == ("3way", True, True, "auto")
    assert sgbm_params(StereoConfig(num_disparities=64), scale=0.5)["numDisparities"] == 32
    assert sgbm_params(StereoConfig(p1=10, p2=99), channels=1)["P1"] == 10


@pytest.mark.parametrize("mode", ["sgbm", "3way", "hh"])
def test_constant_shift_recovered(mode):
    d_true = np.full((120, 200), 12.0, np.float32)
    left, right = shifted_pair(d_true)
    disp = compute_disparity(left, right, GEOM, StereoConfig(num_disparities=32, mode=mode))
    assert disp.coverage > 0.6
    assert disp.valid[:, :12].mean() < 0.01  # not seen by the right camera: (almost) no depth there
    assert disp.valid[:, 14:32].mean() > 0.8  # the left strip is matched (pad_left), not given up
    unpadded = compute_disparity(left, right, GEOM, StereoConfig(num_disparities=32, mode=mode, pad_left=False))
    assert not unpadded.valid[:, :32].any()  # without padding: no full search range there
    m = disparity_metrics(disp.values, d_true, disp.valid)
    assert m["epe"] < 0.3 and m["bad1"] < 0.02
    z = disp.depth_m()
    assert np.nanmedian(z) == pytest.approx(500 * 0.1 / 12, rel=0.02)
    assert np.isnan(z[~disp.valid]).all()


def test_downscaled_matching_rescales_disparity():
    d_true = np.full((160, 256), 20.0, np.float32)
    left, right = shifted_pair(d_true, seed=3)
    disp = compute_disparity(left, right, GEOM, StereoConfig(num_disparities=48, downscale=0.5))
    assert disp.values.shape == d_true.shape
    assert np.median(disp.values[disp.valid]) == pytest.approx(20.0, abs=0.5)


def test_lr_check_removes_occluded_strip():
    # a near square in front of a far background: the background left of it is occluded in the right view
    d_true = np.full((120, 240), 8.0, np.float32)
    d_true[30:90, 120:180] = 24.0
    left, right = shifted_pair(d_true, seed=5)
    plain = StereoMatcher(*GEOM, config=StereoConfig(num_disparities=32, disp12_max_diff=-1,
                                                     lr_check=False)).raw(left, right)
    lr = StereoMatcher(*GEOM, config=StereoConfig(num_disparities=32, disp12_max_diff=-1, lr_check=True)).raw(left,
                                                                                                               right)
    bad_plain = plain[1] & (np.abs(plain[0] - d_true) > 2)
    bad_lr = lr[1] & (np.abs(lr[0] - d_true) > 2)
    good_plain = plain[1] & ~bad_plain
    good_lr = lr[1] & ~bad_lr
    removed_bad = bad_plain.sum() - bad_lr.sum()
    removed_good = good_plain.sum() - good_lr.sum()
    assert bad_plain.sum() > 100 and removed_bad > 0
    # it removes a far larger share of the wrong matches than of the right ones
    assert removed_bad / bad_plain.sum() > 5 * removed_good / good_plain.sum()


def test_wls_is_in_the_core_install(monkeypatch):
    assert has_ximgproc()  # opencv-contrib-python-headless is the core OpenCV: no extra needed
    import clearway.stereo.disparity as D

    monkeypatch.setattr(D, "has_ximgproc", lambda: False)  # e.g. opencv-python-headless installed over it
    with pytest.raises(MissingExtraError, match="opencv-contrib-python-headless"):
        StereoMatcher(*GEOM, config=StereoConfig(wls=True))


def test_wls_filter():
    d_true = np.full((120, 200), 12.0, np.float32)
    left, right = shifted_pair(d_true, seed=4)
    disp = compute_disparity(left, right, GEOM, StereoConfig(num_disparities=32, wls=True))
    assert disp.coverage > 0.5
    assert np.median(np.abs(disp.values[disp.valid] - 12.0)) < 0.5


def test_mismatched_sizes():
    with pytest.raises(InputError, match="differ in size"):
        compute_disparity(texture(100, 120), texture(100, 128), GEOM)


def test_all_invalid_disparity_raises():
    blank = np.full((100, 160, 3), 128, np.uint8)
    with pytest.raises(InputError, match="no valid pixel"):
        compute_disparity(blank, blank, GEOM)


def test_bad_geometry():
    from clearway.errors import CalibrationError

    with pytest.raises(CalibrationError, match="baseline must be positive"):
        StereoMatcher(500.0, 0.0)
    with pytest.raises(CalibrationError, match="baseline must be positive"):
        compute_disparity(texture(64, 96), texture(64, 96), (500.0, -0.1))


def test_not_rectified_pair_rejected():
    left, right = shifted_pair(np.full((240, 320), 10.0, np.float32), seed=7)
    assert check_rectified(left, right) < 1.0
    with pytest.raises(InputError, match="not rectified"):
        check_rectified(left, np.roll(right, 9, axis=0))


def test_rectifier_undoes_a_rotated_right_camera():
    K = np.array([[400.0, 0, 160], [0, 400.0, 120], [0, 0, 1]])
    left, right = shifted_pair(np.full((240, 320), 10.0, np.float32), seed=9)
    # turn the right camera about the optical axis and tilt it: rows no longer agree
    R = cv2.Rodrigues(np.array([0.03, 0.0, 0.02]))[0]
    H = K @ R @ np.linalg.inv(K)
    right_raw = cv2.warpPerspective(right, H, (320, 240), borderMode=cv2.BORDER_REFLECT)
    with pytest.raises(InputError, match="not rectified"):
        check_rectified(left, right_raw)
    calib = StereoCalibration(K, np.zeros(5), K, np.zeros(5), R, [-0.1, 0, 0], (320, 240))
    rect = Rectifier(calib)
    l2, r2 = rect(left, right_raw)
    assert check_rectified(l2, r2) < 1.0
    assert rect._maps is not None and rect(left, right_raw)[0].shape == l2.shape  # cached maps reused
    with pytest.raises(InputError, match="calibration"):
        rect(left[:200], right_raw[:200])


def test_side_by_side_split():
    frame = np.zeros((10, 20, 3), np.uint8)
    frame[:, 10:] = 255
    a, b = split_side_by_side(frame)
    assert a.shape == b.shape == (10, 10, 3) and a.max() == 0 and b.min() == 255
    with pytest.raises(InputError, match="even width"):
        split_side_by_side(np.zeros((10, 21, 3), np.uint8))


def test_colormap_invalid_black_near_warm():
    d = np.array([[0, 10, 60]], np.float32).repeat(4, 0)
    img = colorize_disparity(d, d > 0, max_disparity=60)
    assert img.shape == (4, 3, 3) and (img[:, 0] == 0).all()
    assert img[0, 2, 2] > img[0, 2, 0]  # near = red-ish (BGR: R > B)


def test_middlebury_adirondack_end_to_end():
    base = shared_path("data", "stereo", "middlebury2014_Q", "Adirondack")
    left, right = cv2.imread(str(base / "im0.png")), cv2.imread(str(base / "im1.png"))
    calib = load_calibration(base / "calib.txt")
    disp = compute_disparity(left, right, calib)  # clearway defaults: seed 004 SGBM, 64 disparities
    gt = _read_pfm(base / "disp0GT.pfm")
    nocc = np.isfinite(gt) & (cv2.imread(str(base / "mask0nocc.png"), 0) == 255)
    m = disparity_metrics(disp.values, gt, disp.valid, nocc)
    # measured (docs/stereo.md): coverage 0.897, EPE 1.04 px, bad-2 0.059 on non-occluded GT
    assert m["coverage"] > 0.85 and m["epe"] < 1.3 and m["bad2"] < 0.08
    z = disp.depth_m()
    zgt = calib.focal_px * calib.baseline_m / (gt + calib.doffs)
    ok = disp.valid & np.isfinite(gt)
    assert np.median(np.abs(z[ok] - zgt[ok])) < 0.05  # metres, with doffs


def _read_pfm(path):
    with open(path, "rb") as f:
        assert f.readline().strip() in (b"Pf", b"PF")
        w, h = (int(v) for v in f.readline().split())
        scale = float(f.readline())
        data = np.fromfile(f, "<f4" if scale < 0 else ">f4").reshape(h, w)
    return np.flipud(data).astype(np.float32)
