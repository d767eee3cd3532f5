import cv2
import numpy as np
import pytest

from clearway.config import StereoConfig, load_config
from clearway.errors import CalibrationError
from clearway.pipeline import FunctionStage, Pipeline
from clearway.stereo.obstacles import fit_ground, ground_from_geometry, height_above_ground, obstacle_map
from clearway.stereo.stage import build_collision, build_disparity, build_distance
from clearway.types import Action, Detections, Disparity, Frame, WarningLevel

from support.paths import shared_path
from support.stereo_synth import shifted_pair

F, B, CY, H_CAM = 500.0, 0.1, 119.5, 1.0
S = StereoConfig()  # the obstacle height band lives in the config


def floor_scene(with_box=True):
    """Disparity of a level camera 1 m above a flat floor (rows below the horizon), far wall above,
    and optionally a 0.8 m tall box standing on the floor at 5 m."""
    h, w = 240, 320
    rows = np.arange(h, dtype=np.float32)[:, None]
    a = B / H_CAM
    d = np.where(rows > CY + 4, a * (rows - CY), 2.0).astype(np.float32).repeat(w, 1)  # wall: Z = 25 m
    if with_box:
        d_box = F * B / 5.0  # 10 px
        v_bottom = CY + d_box / a  # the floor row at 5 m
        d[int(v_bottom - 0.8 * F / 5.0): int(v_bottom), 120:200] = d_box
    return d


def test_flat_floor_is_not_an_obstacle_but_a_box_is():
    d = floor_scene()
    disp = Disparity(d, np.ones_like(d, bool), F, B)
    g = fit_ground(disp)
    assert g is not None and g.camera_height_m == pytest.approx(H_CAM, rel=0.02)
    assert g.horizon_row == pytest.approx(CY, abs=1.0)
    hgt = height_above_ground(disp, g)
    assert np.nanmax(np.abs(hgt[200:, :100])) < 0.05  # the floor is at height 0
    om = obstacle_map(disp, 20.0, g, S.obstacle_min_height_m, S.obstacle_max_height_m)
    assert om[200:, :100].max() == 0 and om[200:, 220:].max() == 0  # floor
    assert om[:100].max() == 0  # the wall is beyond range
    assert om[160:190, 130:190].min() == 1  # the box
    geo = obstacle_map(disp, 20.0, ground_from_geometry(disp, H_CAM, CY), S.obstacle_min_height_m,
                       S.obstacle_max_height_m)
    assert (geo == om).mean() > 0.99
    kept = obstacle_map(disp, 20.0, None, S.obstacle_min_height_m, S.obstacle_max_height_m)
    assert kept[200:, :100].min() == 1  # without ground removal the floor is kept


def test_sgbm_floor_scene_end_to_end():
    d = floor_scene()
    left, right = shifted_pair(d, seed=11)
    cfg = load_config(overrides={"stereo": {"enabled": True, "focal_px": F, "baseline_m": B, "num_disparities": 32}})
    stage, dist = build_disparity(cfg), build_distance(cfg)
    from clearway.types import FrameResult

    r = FrameResult(Frame(left, right=right))
    stage(r)
    dist(r)
    assert r.extras["stereo_ground"]["camera_height_m"] == pytest.approx(H_CAM, rel=0.05)
    om = r.obstacle_map
    assert om[205:, 40:110].mean() < 0.05 and om[165:185, 135:185].mean() > 0.9
    assert r.depth is not None and r.depth.source == "stereo" and r.depth.metric_m is not None
    assert {"stereo.sgbm", "stereo.check"} <= set(r.timings)


def _kitti_config(**extra):
    calib = shared_path("data", "stereo", "kitti_object_000107", "calib", "000107.txt")
    stereo = {"enabled": True, "calibration": str(calib), "num_disparities": 128, **extra}
    return load_config(overrides={"stereo": stereo, "collision": {"enabled": True, "speed_mps": 13.9},
                                  "grid": {"max_range_m": 30.0}})


def _kitti_frame(t=0.0):
    base = shared_path("data", "stereo", "kitti_object_000107")
    return Frame(cv2.imread(str(base / "image_2" / "000107.png")), timestamp=t,
                 right=cv2.imread(str(base / "image_3" / "000107.png")))


def test_pipeline_on_kitti_000107():
    cfg = _kitti_config()
    # the parked car at the right edge (3.5 m by LiDAR) and the car ahead in the street (21.7 m)
    boxes = np.array([[826, 187, 1241, 374], [472, 179, 541, 232]], np.float32)

    def detector(result):
        result.detections = Detections(boxes, [0.9, 0.8], [2, 2], {2: "car"}, track_id=[1, 2])

    pipe = Pipeline([FunctionStage("detector", detector), build_disparity(cfg)],
                    [build_distance(cfg)], [build_collision(cfg)], concurrent=False)
    r = pipe.process(_kitti_frame())
    assert r.ok, r.errors
    lidar = cv2.imread(str(shared_path("data", "stereo", "kitti_object_000107", "depth_lidar",
                                       "000107_filtered.png")), cv2.IMREAD_UNCHANGED) / 256.0
    from clearway.stereo.distance import box_depth_median

    gt, _ = box_depth_median(np.where(lidar > 0, lidar, np.nan), boxes, 0.5)
    assert r.detections.distance_m == pytest.approx(gt, rel=0.1)
    assert (r.detections.data["valid_px"] >= 20).all()
    assert [w.level for w in r.warnings] == [WarningLevel.SAFE] * 2  # tracked: needs hold_frames = 3
    for t in (0.1, 0.2):
        r2 = pipe.process(_kitti_frame(t))
    # 13.9 m/s: d_safe = 30 m, both cars (3.6 m, 21.7 m) are nearer -> WARNING
    assert [w.level for w in r2.warnings] == [WarningLevel.WARNING, WarningLevel.WARNING]
    assert r.extras["stereo_ground"]["camera_height_m"] == pytest.approx(1.63, abs=0.1)
    assert set(r.timings) >= {"stereo", "stereo.sgbm", "stereo_distance", "collision"}


def test_stage_errors_are_clear():
    with pytest.raises(CalibrationError, match="stereo.calibration"):
        build_disparity(load_config(overrides={"stereo": {"enabled": True}}))
    assert build_disparity(load_config()) is None and build_collision(load_config()) is None
    cfg = load_config(overrides={"stereo": {"enabled": True, "focal_px": F, "baseline_m": B}})
    pipe = Pipeline([build_disparity(cfg)], [build_distance(cfg)], [FunctionStage("r", lambda r: None)])
    mono = pipe.process(Frame(np.zeros((64, 64, 3), np.uint8)))
    assert mono.errors and "right image" in mono.errors[0].message
    assert mono.decision.action is Action.STOP
    left, right = shifted_pair(np.full((120, 160), 8.0, np.float32))
    bad = pipe.process(Frame(left, right=np.roll(right, 10, axis=0)))
    assert "not rectified" in bad.errors[0].message


def test_calibrated_size_mismatch_and_scaling(tmp_path):
    from clearway.types import FrameResult

    base = shared_path("data", "stereo", "middlebury2014_Q", "Adirondack")
    left, right = cv2.imread(str(base / "im0.png")), cv2.imread(str(base / "im1.png"))
    cfg = load_config(overrides={"stereo": {"enabled": True, "calibration": str(base / "calib.txt")}})
    r = FrameResult(Frame(cv2.resize(left, (359, 248)), right=cv2.resize(right, (359, 248))))
    build_disparity(cfg)(r)  # same aspect: the calibration is scaled, f and doffs halve
    assert r.disparity.focal_px == pytest.approx(1038.018 / 2, rel=0.01)
    assert r.disparity.doffs == pytest.approx(53.271 / 2, rel=0.01)
    with pytest.raises(CalibrationError, match="718x496.*aspect"):  # a crop: no rescale can fix it
        build_disparity(cfg)(FrameResult(Frame(left[:, :600], right=right[:, :600])))
    # KITTI object calib files carry no image size: other KITTI sizes are crops, not rescaled
    f = _kitti_frame()
    r = FrameResult(Frame(f.image[:370, :1224], right=f.right[:370, :1224]))
    build_disparity(_kitti_config())(r)
    assert r.disparity.focal_px == pytest.approx(721.5377)


def test_assembly_builds_the_stereo_stages():
    cfg = load_config(overrides={"stereo": {"enabled": True, "focal_px": F, "baseline_m": B},
                                 "collision": {"enabled": True}})
    with Pipeline.from_config(cfg) as pipe:
        names = [s.name for s in pipe.stages]
        assert {"stereo", "stereo_distance", "collision"} <= set(names)
        assert names.index("stereo") < names.index("stereo_distance") < names.index("collision")
        left, right = shifted_pair(floor_scene(), seed=2)
        r = pipe.process(Frame(left, right=right))
        assert r.disparity is not None and r.obstacle_map is not None
