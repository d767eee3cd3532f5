"""Monocular metric geometry: exact formula cases, properties, bad inputs, the stage."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clearway.config import load_config
from clearway.errors import ConfigError
from clearway.geometry import (
    CameraModel,
    EgoCorridor,
    combine,
    ground_distance,
    ground_distance_sigma,
    object_geometry,
    size_distance,
    ttc_two_frames,
)
from clearway.geometry.camera import camera_from_config
from clearway.geometry.ground import ground_row
from clearway.types import Detections, Frame, FrameResult

KITTI_F, KITTI_CX, KITTI_CY = 721.5377, 609.5593, 172.854


def kitti_camera(pitch: float = 0.0) -> CameraModel:
    return CameraModel(KITTI_F, KITTI_F, KITTI_CX, KITTI_CY, 1242, 375, 1.65, pitch)


# --------------------------------------------------------------------------- exact formula cases


def test_ground_distance_is_stein_formula_for_a_level_camera():
    cam = kitti_camera()
    # Z = f H / (y - y_h): 721.5377 * 1.65 / (232.854 - 172.854) = 19.842 m
    assert ground_distance(cam, np.array([KITTI_CY + 60.0]))[0] == pytest.approx(KITTI_F * 1.65 / 60.0, rel=1e-12)
    assert ground_distance(cam, np.array([KITTI_CY + 60.0]))[0] == pytest.approx(19.8423, abs=1e-4)


def test_ground_distance_with_pitch_matches_projection():
    cam = kitti_camera(pitch=math.radians(3.0))
    z = np.array([4.0, 10.0, 25.0, 60.0])
    rows = ground_row(cam, z)
    np.testing.assert_allclose(ground_distance(cam, rows), z, rtol=1e-9)
    # the horizon moved up by f tan(3 deg)
    assert cam.horizon_row == pytest.approx(KITTI_CY - KITTI_F * math.tan(math.radians(3.0)))


def test_bottom_at_or_above_horizon_is_unknown_not_negative_or_infinite():
    cam = kitti_camera()
    z = ground_distance(cam, np.array([KITTI_CY - 20.0, KITTI_CY, KITTI_CY + 1e-9, 0.0]))
    assert np.isnan(z).all()
    z, s = ground_distance_sigma(cam, np.array([KITTI_CY - 5.0]), 1.5, 4.0, 0.05)
    assert np.isnan(z).all() and np.isnan(s).all()


def test_size_prior_distance_exact():
    cam = kitti_camera()
    z, s = size_distance(cam, np.array([60.0]), np.array([1.70]), np.array([0.10]), 1.5)
    assert z[0] == pytest.approx(KITTI_F * 1.70 / 60.0)
    assert s[0] == pytest.approx(z[0] * math.hypot(0.10 / 1.70, math.sqrt(2) * 1.5 / 60.0))


def test_ttc_two_frames_formula():
    # s = 1.05 over 0.1 s: TTC = 0.1 / 0.05 = 2 s; a shrinking box never collides
    assert ttc_two_frames(0.1, 1.05) == pytest.approx(2.0)
    assert ttc_two_frames(0.1, 0.95) == math.inf
    assert ttc_two_frames(0.1, 1.0) == math.inf


def test_inverse_variance_combination():
    z, s, conflict = combine([(np.array([10.0]), np.array([1.0])), (np.array([12.0]), np.array([2.0]))])
    assert z[0] == pytest.approx((10 / 1 + 12 / 4) / (1 + 1 / 4))
    assert s[0] == pytest.approx(1 / math.sqrt(1.25))
    assert not conflict[0]


def test_combination_drops_the_odd_one_out_and_resolves_a_tie_towards_near():
    # ground and size agree at ~20 m, a depth model says 2 m: majority wins
    z, _, conflict = combine([(np.array([20.0]), np.array([1.0])), (np.array([21.0]), np.array([1.5])),
                              (np.array([2.0]), np.array([1.0]))])
    assert 20 <= z[0] <= 21 and conflict[0]
    # two estimates that disagree: the nearer, with a sigma covering the other
    z, s, conflict = combine([(np.array([20.0]), np.array([1.0])), (np.array([5.0]), np.array([1.0]))])
    assert z[0] == 5.0 and s[0] == pytest.approx(7.5) and conflict[0]
    z, s, _ = combine([(np.array([np.nan]), np.array([np.nan]))])
    assert np.isnan(z[0]) and np.isnan(s[0])


# --------------------------------------------------------------------------- properties


@settings(max_examples=60, deadline=None)
@given(v1=st.floats(1.0, 200.0), dv=st.floats(0.1, 100.0), pitch=st.floats(-0.15, 0.15),
       height=st.floats(0.3, 3.0))
def test_distance_decreases_as_the_contact_row_moves_down(v1, dv, pitch, height):
    cam = CameraModel(700.0, 700.0, 640.0, 180.0, 1280, 720, height, pitch)
    v = cam.horizon_row + np.array([v1, v1 + dv])
    z = ground_distance(cam, v)
    assert np.isfinite(z).all() and (z > 0).all()
    assert z[1] < z[0]


@settings(max_examples=60, deadline=None)
@given(z0=st.floats(5.0, 60.0), speed=st.floats(0.5, 30.0), size_m=st.floats(0.5, 4.0), f=st.floats(500, 2000),
       scale=st.floats(0.5, 10.0))
def test_scale_ttc_is_exact_and_scale_invariant(z0, speed, size_m, f, scale):
    from clearway.geometry import ScaleTTC

    ttc_true = None
    out = []
    for factor in (1.0, scale):
        est = ScaleTTC(window=8, min_samples=4, min_rate=0.0)
        t = np.arange(6) * 0.1
        z = z0 - speed * t
        if z[-1] <= 0.5:
            return
        for ti, zi in zip(t, z):
            r = est.update(np.array([1]), np.array([factor * f * size_m / zi]), float(ti))
        ttc_true = z[-1] / speed
        out.append(r[0])
    assert out[0] == pytest.approx(ttc_true, rel=1e-6)
    assert out[1] == pytest.approx(out[0], rel=1e-6)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(-6.0, 6.0), z=st.floats(3.0, 60.0), pitch=st.floats(-0.1, 0.1))
def test_position_round_trip_of_a_ground_point(x, z, pitch):
    cam = CameraModel(800.0, 800.0, 640.0, 360.0, 1280, 720, 1.4, pitch)
    u, v = cam.project(np.array([x]), np.array([1.4]), np.array([z]))
    box = np.array([[u[0] - 5, v[0] - 40, u[0] + 5, v[0]]])
    g = object_geometry(cam, box, ["pole"], size_prior=False)
    assert g.distance_m[0] == pytest.approx(z, rel=1e-6)
    # the footprint (bottom corners) is centred on the point; X of the box centre is within the box
    assert (g.x_left_m[0] + g.x_right_m[0]) / 2 == pytest.approx(x, abs=1e-6)
    assert g.x_left_m[0] <= g.xyz_m[0, 0] + 0.05 * z and g.xyz_m[0, 0] <= g.x_right_m[0] + 0.05 * z


# --------------------------------------------------------------------------- corridor


def test_corridor_in_path():
    c = EgoCorridor(1.8, 0.0, 60.0)
    res = c.in_path(np.array([-0.5, 2.0, -4.0, np.nan, -0.5]), np.array([0.5, 3.6, -1.9, 1.0, 0.5]),
                    np.array([10.0, 10.0, 10.0, 10.0, 80.0]))
    assert res.tolist() == [1, 0, 0, -1, 0]


def test_corridor_from_config_widths():
    cfg = load_config()
    assert EgoCorridor.from_config(cfg.geometry).half_width_m == pytest.approx(0.5)
    veh = load_config(overrides=["geometry.corridor='vehicle'"])
    assert EgoCorridor.from_config(veh.geometry).half_width_m == pytest.approx(1.8)
    robot = load_config(overrides=["geometry.corridor='robot'", "geometry.robot_width_m=0.8"])
    assert EgoCorridor.from_config(robot.geometry, lateral_offset_m=0.2).bounds == pytest.approx((-0.7, 0.3))


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("override, key", [
    ("camera.height_m=-1.2", "camera.height_m"),
    ("camera.focal_px=0", "camera.focal_px"),
    ("camera.hfov_deg=0", "camera.hfov_deg"),
    ("camera.horizon_y=1.4", "camera.horizon_y"),
])
def test_impossible_camera_values_name_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(overrides=["camera.enabled=true", "camera.hfov_deg=70", override])


def test_horizon_row_outside_the_image_is_a_config_error():
    with pytest.raises(ConfigError, match="camera.horizon_row"):
        load_config(overrides=["camera.horizon_row=500", "camera.image_size=[640, 360]"])


def test_camera_without_intrinsics_or_with_a_steep_pitch_fails_at_start_up():
    from clearway.pipeline import Pipeline

    with pytest.raises(ConfigError, match="camera.calibration, camera.focal_px or camera.hfov_deg"):
        Pipeline.from_config(load_config(overrides=["camera.enabled=true"]))
    with pytest.raises(ConfigError, match="camera.pitch_deg"):
        Pipeline.from_config(load_config(overrides=["camera.enabled=true", "camera.hfov_deg=70",
                                                    "camera.pitch_deg=50"]))


def test_camera_model_rescales_with_the_frame(shared):
    calib = shared("data", "depth", "kitti_object", "calib", "000001.txt")
    cfg = load_config(overrides=["camera.enabled=true", f"camera.calibration='{calib}'",
                                 "camera.image_size=[1242, 375]"]).camera
    cam = camera_from_config(cfg, (621, 188))
    assert cam.fx == pytest.approx(KITTI_F / 2)
    assert cam.cx == pytest.approx(KITTI_CX / 2)
    assert cam.fy == pytest.approx(KITTI_F * 188 / 375)


# --------------------------------------------------------------------------- the stage


def _stage(*overrides: str):
    from clearway.geometry.stage import GeometryStage

    return GeometryStage(load_config(overrides=["camera.enabled=true", "camera.hfov_deg=70",
                                                "camera.height_m=1.5", *overrides]))


def test_stage_fills_positions_sigma_and_in_path():
    stage = _stage("source.target_width=640")
    cam = stage.camera(640, 360)
    # a person standing 8 m ahead on the centre line, and one 3 m to the right
    boxes = []
    for x in (0.0, 3.0):
        u, v = cam.project(np.array([x]), np.array([1.5]), np.array([8.0]))
        h = cam.fy * 1.70 / 8.0
        boxes.append([u[0] - 12, v[0] - h, u[0] + 12, v[0]])
    r = FrameResult(Frame(np.zeros((360, 640, 3), np.uint8)))
    r.detections = Detections(boxes, [0.9, 0.9], [0, 0], {0: "person"})
    stage(r)
    d = r.detections
    np.testing.assert_allclose(d.distance_m, [8.0, 8.0], rtol=1e-3)
    np.testing.assert_allclose(d.xyz_m[:, 0], [0.0, 3.0], atol=0.02)
    assert d.data["in_path"].tolist() == [1, 0]
    assert (d.data["distance_sigma_m"] > 0).all() and np.isfinite(d.xyz_sigma_m).all()
    rec = r.to_dict()["detections"][0]
    assert rec["xyz_m"][2] == pytest.approx(8.0, rel=1e-3) and rec["in_path"] == 1
    assert r.extras["geometry"]["horizon_row"] == pytest.approx(179.5)


def test_stage_gives_unknown_distance_above_the_horizon():
    stage = _stage("source.target_width=640")
    r = FrameResult(Frame(np.zeros((360, 640, 3), np.uint8)))
    r.detections = Detections([[300, 50, 340, 120]], [0.9], [0], {0: "kite"})
    stage(r)
    assert np.isnan(r.detections.distance_m[0]) and r.detections.data["in_path"][0] == -1
    assert bool(r.detections.data["above_horizon"][0])
    assert r.to_dict()["detections"][0]["distance_m"] is None


# --------------------------------------------------------------------------- batched TTC = scalar TTC


@settings(max_examples=80, deadline=None)
@given(k=st.integers(2, 8), seed=st.integers(0, 10_000))
def test_batched_theil_sen_ttc_equals_the_collision_stage_reference(k, seed):
    from clearway.geometry.ttc import batch_ttc
    from clearway.stereo.collision import time_to_collision

    rng = np.random.default_rng(seed)
    t = np.sort(rng.random(k)) * 2
    y = rng.random(k)
    ref = time_to_collision(t, y, 3)
    pad = np.full(8 - k, np.nan)
    order = rng.permutation(8)  # a ring buffer holds the samples in any order
    got = batch_ttc(np.concatenate([t, pad])[order][None], np.concatenate([y, pad])[order][None], 3)[0]
    assert (math.isnan(ref) and math.isnan(got)) or got == pytest.approx(ref, rel=1e-9)


def test_scale_ttc_receding_and_untracked():
    from clearway.geometry import ScaleTTC

    est = ScaleTTC(min_samples=3)
    for i in range(6):
        out = est.update(np.array([4, -1]), np.array([100.0 / (1 + 0.1 * i), 50.0]), i * 0.1)
    assert out[0] == math.inf and math.isnan(out[1])


# --------------------------------------------------------------------------- sensors: stereo, depth model


def test_two_monocular_cues_never_outvote_stereo():
    cam = kitti_camera()
    # a car whose ground contact and size both say ~6 m; stereo (sigma 2 cm) says 3.6 m
    f, hc = KITTI_F, 1.65
    y2 = KITTI_CY + f * hc / 6.0
    box = np.array([[700.0, y2 - f * 1.52 / 6.0, 900.0, y2]])
    alone = object_geometry(cam, box, ["car"])
    assert alone.distance_m[0] == pytest.approx(6.0, rel=0.02)
    fused = object_geometry(cam, box, ["car"], extra=[(np.array([3.6]), np.array([0.02]))])
    assert fused.distance_m[0] == pytest.approx(3.6, abs=0.01)
    assert fused.method[0] == "fused"
    # consistent stereo refines the estimate
    fused = object_geometry(cam, box, ["car"], extra=[(np.array([6.05]), np.array([0.05]))])
    assert fused.distance_m[0] == pytest.approx(6.05, abs=0.02) and fused.sigma_m[0] < alone.sigma_m[0]


def _stage_with_depth(metric_scale: float):
    from clearway.types import DepthMap

    stage = _stage("source.target_width=640")
    cam = stage.camera(640, 360)
    vv, _ = np.mgrid[0:360, 0:640].astype(np.float64)
    ground = ground_distance(cam, vv.ravel()).reshape(360, 640)
    metric = (ground / metric_scale).astype(np.float32)  # a depth model off by metric_scale on the ground
    u, v = cam.project(np.array([0.0]), np.array([1.5]), np.array([10.0]))
    h = cam.fy * 1.70 / 10.0
    box = [u[0] - 10, v[0] - h, u[0] + 10, v[0]]
    metric[int(v[0] - h):int(v[0]), int(u[0] - 10):int(u[0] + 10)] = 10.0 / metric_scale
    r = FrameResult(Frame(np.zeros((360, 640, 3), np.uint8)))
    r.depth = DepthMap(np.zeros((360, 640), np.float32), metric_m=np.nan_to_num(metric, nan=np.nan))
    r.detections = Detections([box], [0.9], [0], {0: "person"})
    stage(r)
    return r


def test_depth_model_is_used_only_when_it_agrees_with_the_ground_plane():
    ok = _stage_with_depth(1.0)
    assert ok.extras["geometry"]["depth_ground_scale"] == pytest.approx(1.0, abs=0.01)
    assert ok.detections.data["distance_method"][0] == "fused"
    # an indoor model on a road: 4x too near everywhere -> not trusted, geometry alone
    bad = _stage_with_depth(4.0)
    assert bad.extras["geometry"]["depth_ground_scale"] == pytest.approx(4.0, rel=0.01)
    assert bad.detections.data["distance_method"][0] == "ground+size"
    assert bad.detections.distance_m[0] == pytest.approx(10.0, rel=0.02)
